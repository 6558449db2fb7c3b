"""DepthPaint through the engine: the layer it paints, the side views that show the depth, scripts from a
file or inline, content-hashed scripts and one-line errors naming the script and the op."""
import itertools
import textwrap

import numpy as np
import pytest

import swgraph
import testnodes
from swgraph.errors import GraphError

H, W = 120, 160
_keys = itertools.count()
RED, BLUE = (0.8, 0.1, 0.1), (0.1, 0.1, 0.8)


def two_squares():
    """A grey image with a red square left of centre and a blue one right of it."""
    img = np.full((H, W, 3), 0.4, np.float32)
    img[45:75, 30:60] = RED
    img[45:75, 100:130] = BLUE
    return img


SCRIPT = """\
base: 4
ops:
  - {op: region, name: near, seed: [45, 60], tolerance: 0.05}
  - {op: set, region: near, depth: 2}
  - {op: set, seed: [115, 60], depth: 8}
"""


def graph(image, channels=("R", "G", "B"), **params):
    key = f"paint-{next(_keys)}"
    unused = (np.zeros((image.shape[0], image.shape[1], 1), np.float32), ["A"])  # TestPlanes' other outputs
    testnodes.PLANES[key] = {"image": (image, list(channels)), "background": unused, "matte": unused,
                             "truth": unused}
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("DepthPaint", "paint", image="src.image", **params)
    return g


def script_file(tmp_path, text, name="depth.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_the_layer_holds_the_image_and_the_painted_depth(tmp_path):
    img = two_squares()
    g = graph(img, script=script_file(tmp_path, SCRIPT))
    layer = g.value("paint.layer", 0)
    assert layer.channels == ["R", "G", "B", "A", "Z"]
    assert (layer.width, layer.height) == (W, H) and layer.data_window == (0, 0, W, H)
    px = layer.full()
    np.testing.assert_array_equal(px[..., :3], img)
    assert (px[..., 3] == 1).all()
    z = px[..., 4]
    assert np.isfinite(z).all() and (z > 0).all()
    assert (z[45:75, 30:60] == 2).all() and (z[45:75, 100:130] == 8).all()
    z_bg = z.copy()
    z_bg[45:75, 30:60] = 4
    z_bg[45:75, 100:130] = 4
    assert (z_bg == 4).all()


def test_alpha_comes_from_the_image(tmp_path):
    img = np.dstack([two_squares(), np.full((H, W), 0.5, np.float32)])
    g = graph(img, channels="RGBA", script_text="[{op: set, depth: 3}]")
    px = g.value("paint.layer", 0).full()
    assert (px[..., 3] == 0.5).all() and (px[..., 4] == 3).all()


def test_an_inline_plane_is_linear_in_inverse_depth():
    text = "ops:\n  - {op: plane, points: [[0.5, 0.5, 2], [159.5, 0.5, 2], [0.5, 119.5, 10]]}\n"
    g = graph(two_squares(), script_text=text)
    z = g.value("paint.layer", 0).full()[..., 4].astype(np.float64)
    inv = 1 / z
    assert z[0, 0] == pytest.approx(2, rel=1e-6) and z[119, 0] == pytest.approx(10, rel=1e-6)
    np.testing.assert_allclose(np.diff(inv, 2, axis=0), 0, atol=1e-6)  # linear down the image
    np.testing.assert_allclose(inv, np.broadcast_to(inv[:, :1], inv.shape), rtol=1e-6)  # constant across it


def centroid_x(cell, colour):
    r, g, b = cell[..., 0], cell[..., 1], cell[..., 2]
    mask = (r > 0.5) & (b < 0.3) if colour == "red" else (b > 0.5) & (r < 0.3)
    assert mask.sum() > 20, colour
    ys, xs = np.nonzero(mask)
    return xs.mean(), ys.mean()


def test_the_side_views_show_nearer_regions_moving_more(tmp_path):
    g = graph(two_squares(), script=script_file(tmp_path, SCRIPT))
    sides = g.value("paint.sides", 0)
    assert (sides.width, sides.height) == (3 * W // 2, 3 * H // 2)  # a cross of 80 x 60 cells
    px = sides.full()
    assert np.isfinite(px).all()
    cw, ch = W // 2, H // 2
    cell = {name: px[r * ch:(r + 1) * ch, c * cw:(c + 1) * cw] for name, (c, r) in
            {"left": (0, 1), "right": (2, 1), "up": (1, 0), "down": (1, 2), "centre": (1, 1)}.items()}
    assert (px[:ch, :cw, :3] == 0).all() and (px[..., 3] == 1).all()  # opaque, the corners black
    # The centre is the image itself (at half size).
    assert centroid_x(cell["centre"], "red")[0] == pytest.approx(22, abs=0.5)
    # Seen from a camera moved left (and turned to the centre at the median depth, 4), what is nearer than
    # that moves right and what is farther moves left; from the right, the opposite.
    red = centroid_x(cell["left"], "red")[0] - centroid_x(cell["right"], "red")[0]
    blue = centroid_x(cell["left"], "blue")[0] - centroid_x(cell["right"], "blue")[0]
    assert red > 3 and blue < -1.5, (red, blue)
    # Parallax goes with 1/depth - 1/4: 1/4 for the red square (depth 2), -1/8 for the blue (8).
    assert abs(red) > 1.5 * abs(blue), (red, blue)
    # The same up and down: from a camera moved up, the near square moves down.
    up = centroid_x(cell["up"], "red")[1] - centroid_x(cell["down"], "red")[1]
    assert up > 3, up
    # Left and right views differ from each other and from the centre.
    assert np.abs(cell["left"] - cell["right"]).max() > 0.3


def test_sheet_scale_sizes_the_contact_sheet():
    g = graph(two_squares(), script_text="[{op: set, depth: 5}]", sheet_scale=0.25)
    sides = g.value("paint.sides", 0)
    assert (sides.width, sides.height) == (120, 90)
    assert sides.channels == ["R", "G", "B", "A"]


def test_an_edited_script_file_recomputes(tmp_path):
    path = script_file(tmp_path, "[{op: set, depth: 3}]")
    g = graph(two_squares(), script=path)
    cache = str(tmp_path / "cache")
    assert (g.value("paint.layer", 0, cache=cache).full()[..., 4] == 3).all()
    script_file(tmp_path, "[{op: set, depth: 6}]")  # same path, new content
    assert (g.value("paint.layer", 0, cache=cache).full()[..., 4] == 6).all()


def test_a_graph_file_resolves_the_script_beside_it(tmp_path):
    (tmp_path / "paint").mkdir()
    script_file(tmp_path / "paint", "base: 7\nops: []\n", "bg.yaml")
    gf = tmp_path / "g.yaml"
    gf.write_text(textwrap.dedent("""\
        frames: 0
        nodes:
          bg: {type: CheckerBoard, width: 64, height: 48}
          depth: {type: DepthPaint, image: bg.image, script: paint/bg.yaml}
        """))
    g = swgraph.load(str(gf))
    z = g.value("depth.layer", 0, cache=str(tmp_path / "cache")).full()[..., 4]
    assert z.shape == (48, 64) and (z == 7).all()


@pytest.mark.parametrize("text, pieces", [
    ("ops:\n  - {op: set, depth: 2}\n  - {op: polygn, depth: 3}\n", [":3:", "ops[1]", "unknown op 'polygn'"]),
    ("ops:\n  - {op: region, name: a, polygon: [[0, 0], [9, 9]]}\n", [":2:", "ops[0] (region)", "at least 3 points"]),
    ("ops:\n  - {op: set, depth: -2}\n", [":2:", "ops[0] (set)", "depth must be positive"]),
    ("ops:\n  - {op: set, seed: [500, 10], depth: 2}\n", ["ops[0] (set)", "seed [500, 10] is outside the 160x120 image"]),
    ("ops:\n  - {op: set, region: wall, depth: 2}\n", ["ops[0] (set)", "region 'wall' is not defined"]),
])
def test_a_bad_script_names_the_file_the_op_and_the_line(tmp_path, text, pieces):
    path = script_file(tmp_path, text, "bad_depth.yaml")
    g = graph(two_squares(), script=path)
    with pytest.raises(GraphError) as e:
        g.value("paint.layer", 0)
    msg = str(e.value)
    assert "\n" not in msg
    assert "bad_depth.yaml" in msg and "paint" in msg and e.value.port == "script", msg
    for piece in pieces:
        assert piece in msg, msg


def test_errors_in_an_inline_script_and_in_the_params():
    with pytest.raises(GraphError, match=r"script_text:1: ops\[0\] \(set\): depth must be positive"):
        graph(two_squares(), script_text="[{op: set, depth: 0}]").value("paint.layer", 0)
    with pytest.raises(GraphError, match="no paint script"):
        graph(two_squares()).value("paint.layer", 0)
    with pytest.raises(GraphError, match="cannot read the paint script .*missing.yaml"):
        graph(two_squares(), script="/nonexistent/missing.yaml").value("paint.layer", 0)
    with pytest.raises(GraphError, match="max_depth"):
        graph(two_squares(), script_text="[]", min_depth=5.0, max_depth=1.0).value("paint.layer", 0)


def test_outputs_do_not_depend_on_jobs_or_runs(tmp_path):
    g = graph(two_squares(), script=script_file(tmp_path, SCRIPT + "  - {op: brush, points: [[20, 20], [140, 100]], "
                                                           "radius: 15, amount: -0.5, falloff: gaussian}\n"))
    digests = {(port, jobs): g.value(f"paint.{port}", 0, jobs=jobs).digest() for port in ("layer", "sides")
               for jobs in (1, 4)}
    assert digests[("layer", 1)] == digests[("layer", 4)] == g.value("paint.layer", 0).digest()
    assert digests[("sides", 1)] == digests[("sides", 4)] == g.value("paint.sides", 0).digest()
