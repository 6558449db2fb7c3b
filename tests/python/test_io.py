"""Read, Write, Over and CheckerBoard: the pixel maths against hand-computed values."""
import os
import shutil

import numpy as np
import pytest

import swgraph
from conftest import run_cli


def srgb_encode(v):
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def constant(g, name, rgba, box=None, w=16, h=12):
    settings = dict(width=w, height=h, color0=list(rgba), color1=list(rgba))
    if box:
        settings["box"] = list(box)
    return g.node("CheckerBoard", name, **settings)


def test_over_is_premultiplied_porter_duff(tmp_path):
    g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    a = constant(g, "a", [0.5, 0.0, 0.0, 0.5], box=[4, 2, 8, 6])
    b = constant(g, "b", [0.0, 0.0, 1.0, 1.0])
    g.node("Over", "over", A=a.image, B=b.image)
    g.node("Over", "half", A=a.image, B=b.image, mix=0.5)
    out = g.value("over.image", 1)
    assert out.data_window == (0, 0, 16, 12)
    px = out.full()
    np.testing.assert_allclose(px[3, 5], [0.5, 0.0, 0.5, 1.0])  # inside A's box
    np.testing.assert_allclose(px[0, 0], [0.0, 0.0, 1.0, 1.0])  # outside: B
    half = g.value("half.image", 1).full()
    np.testing.assert_allclose(half[3, 5], [0.25, 0.0, 0.75, 1.0])


def test_over_without_b_data_keeps_a_and_unites_windows(tmp_path):
    g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    a = constant(g, "a", [0.2, 0.2, 0.2, 1.0], box=[0, 0, 4, 4])
    b = constant(g, "b", [0.1, 0.1, 0.1, 1.0], box=[10, 8, 16, 12])
    g.node("Over", "over", A=a.image, B=b.image)
    out = g.value("over.image", 1)
    assert out.data_window == (0, 0, 16, 12)
    px = out.full()
    np.testing.assert_allclose(px[1, 1], [0.2] * 3 + [1.0], rtol=1e-6)
    np.testing.assert_allclose(px[9, 12], [0.1] * 3 + [1.0], rtol=1e-6)
    np.testing.assert_allclose(px[6, 6], [0, 0, 0, 0])


def test_png_is_written_in_srgb_and_read_back_to_linear(tmp_path):
    g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    values = [0.0, 0.002, 0.2, 0.9]
    c = constant(g, "c", values[:3] + [1.0])
    g.node("Write", "w", image=c.image, path="c.png")
    g.run(cache=str(tmp_path / "cache"))
    raw = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    raw.node("Read", "r", path="c.png", colorspace="raw")
    stored = raw.value("r.image", 1).pixels[0, 0, :3] * 255
    np.testing.assert_array_equal(np.round(stored), np.round(255 * srgb_encode(values[:3])))
    lin = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    lin.node("Read", "r", path="c.png")  # auto: PNG is sRGB
    back = lin.value("r.image", 1).pixels[0, 0, :3]
    np.testing.assert_allclose(back, values[:3], atol=0.002)


@swgraph.register_node
class TestGreyAndMatte:
    doc = "a 4 x 2 ramp 0, 0.25, 0.5, 0.75 as one channel, named by `channel`"
    outputs = [("image", "Image", "the ramp")]
    params = [("channel", "string", "A", "the channel's name")]

    def compute(self, ctx):
        ramp = np.tile(np.array([0.0, 0.25, 0.5, 0.75], np.float32), (2, 1))[..., None]
        return {"image": swgraph.Image(ramp, [ctx.param("channel")])}


def test_a_matte_is_written_as_it_is_and_a_grey_image_in_srgb(tmp_path):
    ramp = np.array([0.0, 0.25, 0.5, 0.75])
    for channel, expected in (("A", ramp), ("Y", srgb_encode(ramp))):
        g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
        g.node("TestGreyAndMatte", "m", channel=channel)
        g.node("Write", "w", image="m.image", path=f"{channel}.png")
        g.run(cache=str(tmp_path / "cache"))
        raw = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
        raw.node("Read", "r", path=f"{channel}.png", colorspace="raw")
        stored = raw.value("r.image", 1).pixels[0, :, 0] * 255
        np.testing.assert_array_equal(np.round(stored), np.round(255 * expected), err_msg=channel)


def test_8_and_16_bit_codes_read_raw_are_code_over_the_largest_code_and_alpha_premultiplies(tmp_path):
    import cv2
    rng = np.random.default_rng(5)
    for dtype, top in ((np.uint8, 255), (np.uint16, 65535)):
        codes = rng.integers(0, top + 1, size=(6, 7), dtype=dtype)
        codes[0, :2] = (0, top)
        rgba = rng.integers(0, top + 1, size=(6, 7, 4), dtype=dtype)
        cv2.imwrite(str(tmp_path / f"m{top}.png"), codes)
        cv2.imwrite(str(tmp_path / f"c{top}.png"), rgba[..., [2, 1, 0, 3]])  # OpenCV writes BGRA
        g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
        g.node("Read", "m", path=f"m{top}.png", colorspace="raw")
        g.node("Read", "c", path=f"c{top}.png", colorspace="raw")
        m, c = g.value("m.image", 1), g.value("c.image", 1)
        assert m.channels == ["Y"] and c.channels == ["R", "G", "B", "A"]
        np.testing.assert_allclose(m.pixels[..., 0], codes / top, rtol=1e-6, atol=0)
        straight = rgba.astype(np.float32) / np.float32(top)  # a PNG's alpha is unassociated; the image's is not
        np.testing.assert_allclose(c.pixels[..., :3], straight[..., :3] * straight[..., 3:], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(c.pixels[..., 3], rgba[..., 3] / top, rtol=1e-6, atol=0)


def test_exr_keeps_float_values_channels_and_data_window(tmp_path):
    g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    c = constant(g, "c", [0.123456789, -2.5, 1e6, 0.5], box=[3, 4, 9, 7], w=20, h=10)
    g.node("Write", "w", image=c.image, path="c.exr", datatype="float")
    g.run(cache=str(tmp_path / "cache"))
    r = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    r.node("Read", "r", path="c.exr")
    img = r.value("r.image", 1)
    src = g.value("c.image", 1)
    assert img.data_window == (3, 4, 9, 7) and (img.width, img.height) == (20, 10)
    assert img.channels == ["R", "G", "B", "A"]
    np.testing.assert_array_equal(img.pixels, src.pixels)


@pytest.mark.parametrize("ext", ["png", "jpg", "exr"])
def test_a_still_written_at_every_frame_is_the_same_file_and_its_settings_still_count(tmp_path, ext):
    # A held still's later frames reuse the bytes encoded at the first (no second encode), so every frame's
    # file is that one; written another way (another datatype), it is encoded anew.
    g = swgraph.Graph(frames="0-3", base_dir=str(tmp_path))
    g.node("CheckerBoard", "moving", width=40, height=30, size=5, velocity=[1, 0])
    g.node("FrameHold", "still", image="moving.image", frame=1)
    g.node("Write", "w", image="still.image", path=f"a/s.####.{ext}")
    g.node("Write", "w16", image="still.image", path=f"b/s.####.{ext}",
           datatype="uint16" if ext == "png" else "float" if ext == "exr" else "uint8", compression="auto")
    g.node("Write", "moving_w", image="moving.image", path=f"c/m.####.{ext}")
    g.run(cache=str(tmp_path / "cache"), jobs=2)
    files = [(tmp_path / "a" / f"s.{t:04d}.{ext}").read_bytes() for t in range(4)]
    assert all(f == files[0] for f in files[1:])
    alone = swgraph.Graph(frames="1", base_dir=str(tmp_path))
    alone.node("CheckerBoard", "moving", width=40, height=30, size=5, velocity=[1, 0])
    alone.node("Write", "w", image="moving.image", path=f"d/s.####.{ext}")
    alone.run(cache=str(tmp_path / "cache2"))
    assert (tmp_path / "d" / f"s.0001.{ext}").read_bytes() == files[0]  # what a fresh encode of frame 1 makes
    if ext != "jpg":
        assert (tmp_path / "b" / f"s.0000.{ext}").read_bytes() != files[0]
    moving = [(tmp_path / "c" / f"m.{t:04d}.{ext}").read_bytes() for t in range(4)]
    assert len(set(moving)) == 4


def test_sequence_patterns_single_images_and_offsets(tmp_path):
    g = swgraph.Graph(frames="1-3", base_dir=str(tmp_path))
    c = g.node("CheckerBoard", "c", width=8, height=8, size=2, velocity=[1, 0])
    g.node("Write", "hashes", image=c.image, path="seq/a.####.exr", datatype="float")
    g.node("Write", "printf", image=c.image, path="seq/b.%04d.exr", datatype="float")
    g.run(cache=str(tmp_path / "cache"))
    assert sorted(os.listdir(tmp_path / "seq")) == [f"{p}.000{i}.exr" for p in "ab" for i in (1, 2, 3)]
    r = swgraph.Graph(frames="1-3", base_dir=str(tmp_path))
    r.node("Read", "seq", path="seq/b.%04d.exr")
    r.node("Read", "shifted", path="seq/a.####.exr", frame_offset=-1)
    r.node("Read", "still", path="seq/a.0002.exr")
    for f in (1, 2, 3):
        np.testing.assert_array_equal(r.value("seq.image", f).pixels, g.value("c.image", f).pixels)
        np.testing.assert_array_equal(r.value("still.image", f).pixels, g.value("c.image", 2).pixels)
    np.testing.assert_array_equal(r.value("shifted.image", 3).pixels, g.value("c.image", 2).pixels)


def test_checkerboard_moves_by_its_velocity(tmp_path):
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    g.node("CheckerBoard", "c", width=32, height=8, size=4, velocity=[2, 0])
    f0 = g.value("c.image", 0).pixels
    f3 = g.value("c.image", 3).pixels
    np.testing.assert_array_equal(f3[:, 6:], f0[:, :-6])
    assert not np.array_equal(f3, f0)


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed (Write previews and test movies need it)")
def test_movies_are_read_frame_by_frame(tmp_path):
    g = swgraph.Graph(frames="0-9", base_dir=str(tmp_path))
    c = g.node("CheckerBoard", "c", width=64, height=48, size=8, velocity=[4, 0],
               color0=[0.05, 0.05, 0.05, 1], color1=[0.8, 0.8, 0.8, 1])
    g.node("Write", "w", image=c.image, path="f/c.####.png", preview="c.mp4")
    report = g.run(cache=str(tmp_path / "cache"))
    assert report["previews"] and os.path.exists(tmp_path / "c.mp4")
    m = swgraph.Graph(frames="0-9", base_dir=str(tmp_path))
    m.node("Read", "movie", path="c.mp4")
    m.node("Read", "png", path="f/c.####.png")
    for f in (0, 5, 9):
        movie = m.value("movie.image", f).pixels[..., :3]
        png = m.value("png.image", f).pixels[..., :3]
        assert movie.shape == png.shape
        # h264 is lossy; the right frame is far closer than a neighbouring one
        assert np.mean(np.abs(movie - png)) < 0.03
        other = m.value("png.image", (f + 1) % 10).pixels[..., :3]
        assert np.mean(np.abs(movie - png)) < 0.5 * np.mean(np.abs(movie - other))


OCIO_CONFIG = """\
ocio_profile_version: 2
roles:
  default: lin
  scene_linear: lin
  data: raw
displays:
  screen:
    - !<View> {name: raw, colorspace: raw}
colorspaces:
  - !<ColorSpace>
    name: lin
  - !<ColorSpace>
    name: raw
    isdata: true
  - !<ColorSpace>
    name: gain2
    to_scene_reference: !<MatrixTransform> {matrix: [2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1]}
"""


def test_ocio_environment_variable_selects_the_config(tmp_path):
    (tmp_path / "config.ocio").write_text(OCIO_CONFIG)
    src = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    c = constant(src, "c", [0.25, 0.125, 0.5, 1.0])
    src.node("Write", "w", image=c.image, path="in.exr", datatype="float")
    src.run(cache=str(tmp_path / "cache"))
    (tmp_path / "g.yaml").write_text(
        "frames: 1-1\nnodes:\n"
        "  r: {type: Read, path: in.exr, colorspace: gain2}\n"
        "  w: {type: Write, image: r.image, path: out.exr, datatype: float}\n"
        "outputs: [w]\n")
    r = run_cli("run", tmp_path / "g.yaml", "--quiet", env={"OCIO": str(tmp_path / "config.ocio")})
    assert r.returncode == 0, r.stderr
    back = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    back.node("Read", "r", path="out.exr")
    np.testing.assert_allclose(back.value("r.image", 1).pixels[0, 0], [0.5, 0.25, 1.0, 1.0], rtol=1e-6)
    # Without the config, gain2 is unknown: a clear error naming the parameter.
    r = run_cli("run", tmp_path / "g.yaml", "--quiet", env={"OCIO": ""})
    assert r.returncode != 0 and "unknown colour space 'gain2'" in r.stderr and "colorspace" in r.stderr


def test_premult_takes_alpha_from_a_matte(tmp_path):
    g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
    c = g.node("TestRamp", "ramp", value=g.node("TestNumber", "n", scale=0.0, bias=0.5).value, width=8, height=4)
    half = np.full((4, 8, 1), 0.25, np.float32)

    # A matte image with one channel: a Python source node built for this test.
    @swgraph.register_node
    class TestQuarterMatte:
        outputs = [("matte", "Image", "0.25 everywhere")]

        def compute(self, ctx):
            return {"matte": swgraph.Image(half, ["A"])}

    m = g.node("TestQuarterMatte", "m")
    g.node("Premult", "p", image=c.image, matte=m.matte)
    g.node("Premult", "self", image=c.image)
    src = g.value("ramp.image", 1).pixels
    out = g.value("p.image", 1).pixels
    np.testing.assert_allclose(out[..., 3], 0.25)
    np.testing.assert_allclose(out[..., :3], src[..., :3] * 0.25, rtol=1e-6)
    np.testing.assert_allclose(g.value("self.image", 1).pixels, src, rtol=1e-6)  # alpha 1: unchanged


def test_premult_with_a_matte_of_a_smaller_data_window_keeps_only_the_overlap():
    g = swgraph.Graph(frames="1-1")
    c = g.node("TestRamp", "ramp", value=g.node("TestNumber", "n", scale=0.0, bias=0.5).value, width=8, height=4)
    patch = np.full((2, 3, 1), 0.5, np.float32)

    @swgraph.register_node
    class TestPatchMatte:
        outputs = [("matte", "Image", "0.5 on x 2..4, y 1..2; nothing elsewhere")]

        def compute(self, ctx):
            return {"matte": swgraph.Image(patch, ["A"], 8, 4, 2, 1)}

    g.node("Premult", "p", image=c.image, matte=g.node("TestPatchMatte", "m").matte)
    out = g.value("p.image", 1)
    assert tuple(out.data_window) == (2, 1, 5, 3)
    src = g.value("ramp.image", 1).pixels
    np.testing.assert_allclose(out.pixels[..., :3], src[1:3, 2:5, :3] * 0.5, rtol=1e-6)
    np.testing.assert_allclose(out.pixels[..., 3], 0.5)


def mosaic_graph(tmp_path, **write):
    g = swgraph.Graph(frames="1-8", base_dir=str(tmp_path))
    c = g.node("CheckerBoard", "c", width=96, height=64, size=8.0, velocity=[2.0, 0.0])
    r = g.node("RegisterBG", "r", image=c.image, model="translation")
    m = g.node("Mosaic", "m", background=r.background, to_frame0=r.to_frame0)
    g.node("Write", "w", image=m.mosaic, **write)
    g.node("Write", "plate", image=c.image, path="plate.####.png")
    return g


def test_a_growing_mosaic_is_written_at_the_last_frame_unless_asked_for_more(tmp_path):
    written = lambda pattern: sorted(p.name for p in tmp_path.glob(pattern))  # noqa: E731
    mosaic_graph(tmp_path, path="a.####.exr").run(nodes=["w", "plate"], cache=str(tmp_path / "c"))
    assert written("a.*.exr") == ["a.0008.exr"]
    assert len(written("plate.*.png")) == 8  # an image that does not grow: every frame
    mosaic_graph(tmp_path, path="b.####.exr", every=3).run(nodes=["w"], cache=str(tmp_path / "c"))
    assert written("b.*.exr") == ["b.0001.exr", "b.0004.exr", "b.0007.exr", "b.0008.exr"]
    mosaic_graph(tmp_path, path="c.####.exr", every=1).run(nodes=["w"], cache=str(tmp_path / "c"))
    assert len(written("c.*.exr")) == 8
    # One file, the last frame's: a path without a frame number is fine where one frame is written.
    mosaic_graph(tmp_path, path="final.exr", every=0).run(nodes=["w"], cache=str(tmp_path / "c"))
    assert written("final*") == ["final.exr"]
    with pytest.raises(swgraph.GraphError, match="every must be"):
        mosaic_graph(tmp_path, path="d.####.exr", every=-2).run(nodes=["w"], cache=str(tmp_path / "c"))


def _jpeg_sequence(tmp_path, frames):
    import cv2
    rng = np.random.default_rng(3)
    for t in frames:
        cv2.imwrite(str(tmp_path / f"f.{t:04d}.jpg"), rng.integers(0, 256, (24, 32, 3), dtype=np.uint8))


def test_a_damaged_frame_of_footage_is_its_neighbours_and_flagged_not_the_end_of_the_run(tmp_path):
    _jpeg_sequence(tmp_path, range(6))
    whole = (tmp_path / "f.0002.jpg").read_bytes()
    (tmp_path / "f.0002.jpg").write_bytes(whole[: len(whole) // 2])  # a copy cut short: libjpeg fills it grey
    (tmp_path / "f.0004.jpg").write_text("not an image")
    (tmp_path / "f.0000.jpg").write_bytes(b"")
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    g.node("Read", "plate", path="f.####.jpg")
    g.node("Read", "strict", path="f.####.jpg", unreadable="error")
    for t, used in [(0, 1), (1, 1), (2, 1), (3, 3), (4, 3), (5, 5)]:  # the frame before, after at the first
        assert g.value("plate.read_frame", t) == used
        assert g.value("plate.flagged", t) == (0 if used == t else 2)
        np.testing.assert_array_equal(g.value("plate.image", t).pixels, g.value("plate.image", used).pixels)
    for t in (0, 2, 4):
        with pytest.raises(swgraph.GraphError, match=rf"node 'strict'.*frame {t}: cannot read .*f\.000{t}\.jpg"):
            g.value("strict.image", t)
    # The run says which frames were replaced, and by which.
    g.node("Write", "out", image="plate.image", path="out.####.png")
    report = g.run(nodes=["out"])
    flags = [(f["node"], f["frame"], f["message"]) for f in g.frame_flags(report)]
    assert [(n, t) for n, t, _ in flags] == [("plate", 0), ("plate", 2), ("plate", 4)]
    assert "frame 1's read instead" in flags[0][2] and "frame 3's read instead" in flags[2][2]
    assert len(os.listdir(tmp_path)) == 6 + 6  # every frame written


def test_a_missing_frame_is_an_error_unless_the_nearest_frame_is_asked_for(tmp_path):
    _jpeg_sequence(tmp_path, [0, 1, 4, 5])
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    g.node("Read", "plate", path="f.####.jpg")
    with pytest.raises(swgraph.GraphError, match=r"frame 2: missing input file .*f\.0002\.jpg \(missing: nearest"):
        g.value("plate.image", 2)
    g.nodes["plate"].set("missing", "nearest")
    assert [g.value("plate.read_frame", t) for t in range(6)] == [0, 1, 1, 4, 4, 5]  # the earlier of two as near
    assert [g.value("plate.flagged", t) for t in range(6)] == [0, 0, 1, 1, 0, 0]
    # The file read instead is what the frame's key holds: a new file there is read, not a stale value.
    before = g.value("plate.image", 3).pixels.copy()
    import cv2
    cv2.imwrite(str(tmp_path / "f.0004.jpg"), np.full((24, 32, 3), 200, np.uint8))
    assert not np.array_equal(g.value("plate.image", 3).pixels, before)


def test_a_grey_mask_saved_as_colour_is_a_matte_and_a_colour_image_is_not(tmp_path):
    import cv2
    grey = np.zeros((12, 16), np.uint8)
    grey[3:9, 4:12] = 255
    grey[5, 6] = 128
    cv2.imwrite(str(tmp_path / "grey.png"), grey)
    cv2.imwrite(str(tmp_path / "as_colour.png"), np.dstack([grey] * 3))
    tinted = np.dstack([grey] * 3)
    tinted[5, 6, 0] = 0
    cv2.imwrite(str(tmp_path / "colour.png"), tinted)
    g = swgraph.Graph(frames="0", base_dir=str(tmp_path))
    constant(g, "c", [0.2, 0.4, 0.6, 1.0])
    for name in ("grey", "as_colour", "colour"):
        g.node("Read", name, path=f"{name}.png", colorspace="raw")
        g.node("Premult", f"cut_{name}", image="c.image", matte=f"{name}.image")
    assert g.value("as_colour.image", 0).channels == ["R", "G", "B"]
    np.testing.assert_array_equal(g.value("cut_as_colour.image", 0).full(), g.value("cut_grey.image", 0).full())
    with pytest.raises(swgraph.GraphError, match="node 'cut_colour'.*input 'matte'.*no A channel, and more than one "
                                                 "channel that differ"):
        g.value("cut_colour.image", 0)


def test_a_grey_picture_is_read_as_grey_rgb_and_a_grey_matte_with_colorspace_raw_as_its_one_channel(tmp_path):
    # Black-and-white footage: every node that takes a frame needs R, G and B, as a compositor's Read gives them.
    import cv2
    codes = np.tile(np.arange(0, 256, 5, dtype=np.uint8), (4, 1))
    cv2.imwrite(str(tmp_path / "grey.0001.png"), codes)
    cv2.imwrite(str(tmp_path / "grey.0001.jpg"), codes, [cv2.IMWRITE_JPEG_QUALITY, 100])
    for ext in ("png", "jpg"):
        g = swgraph.Graph(frames="1-1", base_dir=str(tmp_path))
        g.node("Read", "r", path=f"grey.####.{ext}")
        g.node("Read", "raw", path=f"grey.####.{ext}", colorspace="raw")
        im, raw = g.value("r.image", 1), g.value("raw.image", 1)
        assert im.channels == ["R", "G", "B"] and raw.channels == ["Y"], (im.channels, raw.channels)
        p = im.pixels
        np.testing.assert_array_equal(p[..., 0], p[..., 1])
        np.testing.assert_array_equal(p[..., 0], p[..., 2])
        np.testing.assert_allclose(srgb_encode(p[..., 0]) * 255, raw.pixels[..., 0] * 255, atol=0.01)
        if ext == "png":
            np.testing.assert_allclose(raw.pixels[..., 0] * 255, codes, atol=1e-3)


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed (Write previews and test movies need it)")
def test_a_movie_gives_frames_auto_its_frames_and_a_frame_it_cannot_give_is_a_neighbours(tmp_path):
    g = swgraph.Graph(frames="0-9", base_dir=str(tmp_path))
    g.node("CheckerBoard", "c", width=64, height=48, size=8, velocity=[4, 0])
    g.node("Write", "w", image="c.image", path="f/c.####.png", preview="c.mp4")
    g.run(cache=str(tmp_path / "cache"))
    m = swgraph.Graph(frames="0-0", base_dir=str(tmp_path))
    m.node("Read", "movie", path="c.mp4")
    assert m.range_from_disk() == (0, 9)
    m.nodes["movie"].set("frame_offset", 2)  # file frame = graph frame + 2
    assert m.range_from_disk() == (-2, 7)
    # Past its end (as a movie's last frames are where OpenImageIO cannot decode their B-frames): the nearest
    # frame it can give, flagged, however many in a row.
    past = swgraph.Graph(frames="0-11", base_dir=str(tmp_path))
    past.node("Read", "movie", path="c.mp4")
    assert [past.value("movie.read_frame", t) for t in (9, 10, 11)] == [9, 9, 9]
    assert [past.value("movie.flagged", t) for t in (9, 10, 11)] == [0, 2, 2]


def test_damaged_frames_in_a_row_are_each_the_nearest_that_reads(tmp_path):
    _jpeg_sequence(tmp_path, range(7))
    for t in (2, 3, 4):
        (tmp_path / f"f.000{t}.jpg").write_text("not an image")
    g = swgraph.Graph(frames="0-6", base_dir=str(tmp_path))
    g.node("Read", "plate", path="f.####.jpg")
    assert [g.value("plate.read_frame", t) for t in range(7)] == [0, 1, 1, 1, 5, 5, 6]  # the earlier of two as near
    assert [g.value("plate.flagged", t) for t in range(7)] == [0, 0, 2, 2, 2, 0, 0]


def test_a_frame_of_another_size_than_the_sequences_first_is_a_bad_frame_not_the_end_of_the_run(tmp_path):
    import cv2
    _jpeg_sequence(tmp_path, range(4))
    cv2.imwrite(str(tmp_path / "f.0002.jpg"), np.zeros((12, 16, 3), np.uint8))  # a stray half-size render
    g = swgraph.Graph(frames="0-3", base_dir=str(tmp_path))
    g.node("Read", "plate", path="f.####.jpg")
    assert [g.value("plate.read_frame", t) for t in range(4)] == [0, 1, 1, 3]
    assert [g.value("plate.flagged", t) for t in range(4)] == [0, 0, 2, 0]
    assert {(g.value("plate.image", t).width, g.value("plate.image", t).height) for t in range(4)} == {(32, 24)}
    g.nodes["plate"].set("unreadable", "error")
    with pytest.raises(swgraph.GraphError, match=r"frame 2: .*f\.0002\.jpg is 16 x 12, not the sequence's 32 x 24"):
        g.value("plate.image", 2)
