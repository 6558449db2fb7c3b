"""Bad input: one line naming file, line, node, port and frame; non-zero exit; no
traceback; the cache untouched."""
import shutil
import re

import pytest

import swgraph

from conftest import run_cli, tree_snapshot

GOOD = """\
frames: 1-4
nodes:
  bg:
    type: CheckerBoard
    width: 32
    height: 24
  comp:
    type: Over
    B: bg.image
  out:
    type: Write
    image: comp.image
    path: out/c.####.png
outputs: [out]
"""


def check_error(tmp_path, text, *args, expect, line=None, graph_name="g.yaml"):
    """Run on a good graph first (so a cache exists), then on `text`; check the error."""
    good = tmp_path / graph_name
    good.write_text(GOOD)
    assert run_cli("run", good, "--quiet").returncode == 0
    before = tree_snapshot(tmp_path / ".swgraph-cache")
    good.write_text(text)
    r = run_cli("run", good, "--quiet", *args)
    assert r.returncode != 0
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert err.startswith("swgraph: error: ")
    for piece in expect:
        assert piece in err, err
    if line is not None:
        assert f"g.yaml:{line}:" in err, err
    assert tree_snapshot(tmp_path / ".swgraph-cache") == before
    return err


def test_yaml_syntax_error(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    width: [32"), expect=["YAML syntax error"], line=6)


def test_unknown_node_type_suggests_the_nearest(tmp_path):
    check_error(tmp_path, GOOD.replace("type: Over", "type: Ovr"),
                expect=["node 'comp'", "unknown node type 'Ovr'", "did you mean 'Over'"], line=8)


def test_unknown_parameter(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    widht: 32"),
                expect=["node 'bg' (CheckerBoard)", "'widht'", "did you mean 'width'"], line=5)


def test_wrong_value_type(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    width: wide"),
                expect=["node 'bg'", "'width'", "expects int"], line=5)


def test_a_write_path_whose_extension_is_no_image_format_says_so(tmp_path):
    err = check_error(tmp_path, GOOD.replace("out/c.####.png", "out/c.####.bogus"),
                      expect=["node 'out' (Write)", "parameter 'path'", "no image format is written as '.bogus'"])
    assert ".tmp" not in err  # the temporary file's name is no business of the user's


def test_binary_data_as_a_parameter(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    width: !!binary AAAA"),
                expect=["node 'bg'", "'width'", "not binary data"])


def test_wrong_value_type_in_a_key_names_the_frame(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    width: {default: 32, 3: big}"),
                expect=["node 'bg'", "'width'", "frame 3", "expects int"], line=5)


def test_mismatched_port_types(tmp_path):
    check_error(tmp_path, GOOD.replace("    B: bg.image", "    B: out.file"),
                expect=["node 'comp' (Over)", "'B'", "takes Image but out.file is File"], line=9)


def test_cycle_outside_a_coupled_group(tmp_path):
    text = GOOD.replace("    B: bg.image", "    B: bg.image\n    A: comp2.image") + \
        "  comp2: {type: Over, B: comp.image}\n"
    text = text.replace("outputs: [out]\n", "") + "outputs: [out]\n"
    check_error(tmp_path, text, expect=["cycle outside a declared coupled group"])


def test_missing_input_file_names_frame_and_path(tmp_path):
    text = GOOD.replace("    type: CheckerBoard\n    width: 32\n    height: 24",
                        "    type: Read\n    path: footage/plate.####.png")
    err = check_error(tmp_path, text, expect=["node 'bg' (Read)", "'path'", "frame 1", "missing input file",
                                              "plate.0001.png"], line=5)


def test_frame_spec_that_does_not_parse(tmp_path):
    check_error(tmp_path, GOOD, "--frames", "1-x", expect=["frame spec '1-x' does not parse"])


def test_frames_beyond_the_range_widen_it_on_the_command_line(tmp_path):
    # Not an error: a user runs a graph on more of a clip than the file declares without editing it.
    g = tmp_path / "g.yaml"
    g.write_text(GOOD)
    r = run_cli("run", g, "--frames", "2-9")
    assert r.returncode == 0, r.stderr
    assert "running with frames 1-9" in r.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [f"c.{t:04d}.png" for t in range(2, 10)]
    assert g.read_text() == GOOD  # the file is left as it was


def test_frames_auto_is_the_first_read_nodes_sequence(tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text(GOOD)
    assert run_cli("run", g, "--quiet", "--frames", "3-7").returncode == 0
    auto = tmp_path / "auto.yaml"
    auto.write_text("frames: auto\nnodes:\n  plate: {type: Read, path: out/c.####.png}\n"
                    "  out: {type: Write, image: plate.image, path: copy/c.####.png}\noutputs: [out]\n")
    r = run_cli("run", auto, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "copy").iterdir()) == [f"c.{t:04d}.png" for t in range(3, 8)]
    import swgraph
    assert swgraph.load(str(auto)).range == (3, 7)
    (tmp_path / "empty").mkdir()
    auto.write_text(auto.read_text().replace("out/c.####.png", "empty/c.####.png"))
    r = run_cli("run", auto, "--quiet")
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1
    assert "frames: auto: no files of node 'plate'" in r.stderr and "auto.yaml:1" in r.stderr, r.stderr
    # The path set on the command line is the sequence whose frames run, whatever the file names.
    other = tmp_path / "other"
    other.mkdir()
    for t in (10, 11, 12):
        shutil.copy(tmp_path / "out" / "c.0003.png", other / f"c.{t:04d}.png")
    r = run_cli("run", auto, "--quiet", "--set", "plate.path=other/c.####.png")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "copy").iterdir())[-3:] == ["c.0010.png", "c.0011.png", "c.0012.png"]


def test_bad_connection_text(tmp_path):
    check_error(tmp_path, GOOD.replace("    B: bg.image", "    B: bg"), expect=["'bg' is not a connection"], line=9)


def test_connection_to_unknown_node(tmp_path):
    check_error(tmp_path, GOOD.replace("    B: bg.image", "    B: bgg.image"),
                expect=["node 'comp'", "'B'", "unknown node 'bgg'"], line=9)


def test_unknown_output_node(tmp_path):
    check_error(tmp_path, GOOD.replace("outputs: [out]", "outputs: [outt]"),
                expect=["names no node 'outt'", "did you mean 'out'"], line=14)


def test_bad_set_value(tmp_path):
    check_error(tmp_path, GOOD, "--set", "bg.size=big", expect=["node 'bg'", "'size'", "expects float"])


def test_missing_graph_file(tmp_path):
    r = run_cli("run", tmp_path / "nope.yaml")
    assert r.returncode != 0 and "cannot read graph file" in r.stderr and "Traceback" not in r.stderr


def test_nodes_and_dot_commands(tmp_path):
    r = run_cli("nodes")
    assert r.returncode == 0
    for t in ("Read", "Write", "Over", "CheckerBoard"):
        assert f"\n{t} (version" in "\n" + r.stdout
    r = run_cli("nodes", "Over")
    assert "input  A: Image (optional)" in r.stdout and "param  mix: float = 1.0" in r.stdout
    r = run_cli("nodes", "Ovr")
    assert r.returncode != 0 and "did you mean 'Over'" in r.stderr
    g = tmp_path / "g.yaml"
    g.write_text(GOOD)
    r = run_cli("dot", g)
    assert r.returncode == 0 and r.stdout.startswith("digraph") and '"bg" -> "comp" [label="image -> B"]' in r.stdout


def test_coupled_that_is_not_a_list(tmp_path):
    check_error(tmp_path, GOOD + "coupled: 5\n", expect=["coupled is a list of groups"])


@pytest.mark.parametrize("jobs", ["-3", "100000", "two"])
def test_jobs_out_of_range_is_refused(tmp_path, jobs):
    (tmp_path / "g.yaml").write_text(GOOD)
    r = run_cli("run", tmp_path / "g.yaml", "--quiet", "--jobs", jobs)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "argument --jobs" in r.stderr.splitlines()[-1], r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("frames, expect", [
    ("0-200000000", "200000001 frames; a run takes at most 1,000,000"),
    ("0-1,5-99999999999", "frame 99999999999 is beyond the frame numbers"),
])
def test_a_range_too_long_for_a_run_is_one_line_not_a_hang(tmp_path, frames, expect):
    text = re.sub(r"^frames: .*$", f"frames: {frames}", GOOD, count=1, flags=re.M)
    assert text != GOOD
    check_error(tmp_path, text, expect=[expect], line=1)


def test_a_frame_list_too_long_on_the_command_line_is_one_line(tmp_path):
    check_error(tmp_path, GOOD, "--frames", "0-300000000", expect=["300000001 frames"])


def test_a_frame_number_padded_past_32_digits_is_one_line(tmp_path):
    text = re.sub(r"path: (\S*?)#+", r"path: \1%99999999999d", GOOD, count=1)
    assert text != GOOD
    check_error(tmp_path, text, expect=["padded to more than 32 digits", "parameter 'path'"])


@pytest.mark.parametrize("width", ["4294967360", "99999999999999999999999"])
def test_an_integer_parameter_too_wide_for_the_core_is_one_line_not_a_wrap(tmp_path, width):
    err = check_error(tmp_path, GOOD.replace("    width: 32", f"    width: {width}"),
                      expect=["node 'bg'", "parameter 'width'", f"{width} is beyond the integers"], line=5)
    assert err.count("'width'") == 1, err


def test_a_node_name_given_twice_is_one_line_at_the_second(tmp_path):
    text = GOOD.replace("  comp:\n", "  bg:\n    type: CheckerBoard\n  comp:\n", 1)
    check_error(tmp_path, text, expect=["'bg' is given twice", "first at line 3"], line=7)


def test_a_parameter_given_twice_is_one_line(tmp_path):
    check_error(tmp_path, GOOD.replace("    height: 24\n", "    height: 24\n    width: 64\n", 1),
                expect=["'width' is given twice"], line=7)


@pytest.mark.parametrize("damage, expect", [
    (lambda t: t.replace("# ", "").encode() .replace(b"width: 32", b"width: 32 # caf\xe9"), "not UTF-8 text: byte 0xe9"),
    (lambda t: t.replace("width: 32", "width: 32\x07").encode(), "YAML error"),
    (lambda t: (t + "extra: " + "[" * 20000 + "]" * 20000 + "\n").encode(), "YAML"),
])
def test_bytes_yaml_cannot_read_are_one_line(tmp_path, damage, expect):
    good = tmp_path / "g.yaml"
    good.write_text(GOOD)
    assert run_cli("run", good, "--quiet").returncode == 0
    good.write_bytes(damage(GOOD))
    r = run_cli("run", good, "--quiet")
    err = r.stderr.strip()
    assert r.returncode != 0 and len(err.splitlines()) == 1 and "Traceback" not in err, err[-3000:]
    assert err.startswith("swgraph: error: ") and expect in err, err


def test_a_float_written_as_yaml_1_1_reads_it_is_a_float(tmp_path):
    (tmp_path / "g.yaml").write_text(GOOD.replace("    B: bg.image\n", "    B: bg.image\n    mix: 5e-1\n", 1))
    r = run_cli("run", tmp_path / "g.yaml", "--quiet")
    assert r.returncode == 0, r.stderr


def test_an_exr_compression_that_does_not_exist_is_one_line(tmp_path):
    text = GOOD.replace("path: out/c.####.png", "path: out/c.####.exr\n    compression: bogus", 1)
    assert text != GOOD
    (tmp_path / "g.yaml").write_text(text)
    r = run_cli("run", tmp_path / "g.yaml", "--quiet")
    err = r.stderr.strip()
    assert r.returncode != 0 and len(err.splitlines()) == 1, err
    assert "'bogus' is not an OpenEXR compression" in err and "parameter 'compression'" in err, err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_an_image_larger_than_max_pixels_is_refused_before_it_is_read(tmp_path):
    (tmp_path / "g.yaml").write_text(GOOD)
    assert run_cli("run", tmp_path / "g.yaml", "--quiet").returncode == 0
    (tmp_path / "r.yaml").write_text(
        "frames: 1-2\nnodes:\n  r: {type: Read, path: out/c.####.png, max_pixels: 500}\n"
        "  w: {type: Write, image: r.image, path: again/c.####.png}\noutputs: [w]\n")
    r = run_cli("run", tmp_path / "r.yaml", "--quiet")
    err = r.stderr.strip()
    assert r.returncode != 0 and len(err.splitlines()) == 1, err
    assert "is 32x24 pixels, more than max_pixels (500)" in err and "node 'r'" in err, err
    assert re.search(r"frame ([12]): .*c\.000\1\.png", err), err  # whichever frame a job reached first


def test_a_write_of_several_frames_to_one_file_is_refused(tmp_path):
    err = check_error(tmp_path, GOOD.replace("path: out/c.####.png", "path: out/c.png", 1),
                      expect=["'out/c.png' has no frame number", "4 frames", "node 'out'", "parameter 'path'"])
    (tmp_path / "g.yaml").write_text(GOOD.replace("path: out/c.####.png", "path: out/c.png", 1))
    r = run_cli("run", tmp_path / "g.yaml", "--quiet", "--frames", "2")  # one frame: one file, as asked
    assert r.returncode == 0 and (tmp_path / "out" / "c.png").exists(), r.stderr


RANGED = GOOD.replace("  out:\n", "  reg:\n    type: RegisterBG\n    image: bg.image\n    levels: LEVELS\n  out:\n").replace(
    "outputs: [out]", "outputs: [out, reg]")


def test_a_parameter_outside_its_declared_range_is_the_graphs_error_not_clamped(tmp_path):
    check_error(tmp_path, RANGED.replace("LEVELS", "10"),
                expect=["node 'reg' (RegisterBG)", "parameter 'levels'", "10 is outside 1 to 8"], line=13)
    check_error(tmp_path, RANGED.replace("LEVELS", "0"), expect=["0 is outside 1 to 8"], line=13)
    err = check_error(tmp_path, RANGED.replace("LEVELS", "{default: 4, 3: 12}"), expect=["12 is outside 1 to 8"])
    assert "frame 3" in err or "reg" in err
    r = run_cli("nodes", "RegisterBG")
    assert "levels: int in [1, 8] = 4" in r.stdout, r.stdout


def test_an_alias_that_holds_itself_is_one_line_not_a_hang(tmp_path):
    check_error(tmp_path, GOOD.replace("    width: 32", "    width: &a [*a]"), expect=["a YAML alias holds itself"],
                line=5)


def _out_of_range_cases():
    cases = []
    for name, spec in sorted(swgraph.node_types().items()):
        for p in spec["params"]:
            if p["type"] not in ("int", "float"):
                continue
            step = 1 if p["type"] == "int" else 0.5
            if p.get("min") is not None:
                cases.append((name, p["name"], p["min"] if p["min_open"] else p["min"] - step))
            if p.get("max") is not None:
                cases.append((name, p["name"], p["max"] if p["max_open"] else p["max"] + step))
    return cases


@pytest.mark.parametrize("node_type,param,value", _out_of_range_cases())
def test_a_parameter_outside_its_declared_range_names_file_line_node_and_parameter(tmp_path, node_type, param, value):
    # The declaration is the contract: the engine refuses the value where the graph is read, before any compute.
    kind = next(p["type"] for p in swgraph.node_types()[node_type]["params"] if p["name"] == param)
    value = int(value) if kind == "int" else value
    path = tmp_path / "g.yaml"
    path.write_text(f"frames: 0-1\nnodes:\n  n:\n    type: {node_type}\n    {param}: {value}\n")
    with pytest.raises(swgraph.GraphError) as e:
        swgraph.load(str(path))
    assert f"g.yaml:5: node 'n' ({node_type}), parameter '{param}': " in str(e.value), str(e.value)


@swgraph.register_node
class TestNoSizeImage:
    doc = "An image whose format is 0 px high (a plug-in's mistake)"
    version = 1
    outputs = [("image", "Image", "RGB")]

    def compute(self, ctx):
        import numpy as np
        from swgraph._core import Image
        return {"image": Image(np.zeros((0, 0, 3), np.float32), ["R", "G", "B"], 64, 0, 0, 0)}


def test_an_image_of_no_size_is_its_makers_error_not_a_crash_downstream():
    g = swgraph.Graph(frames="0-1")
    g.node("TestNoSizeImage", "src")
    g.node("HoleFill", "fill", image="src.image", reference="src.image")
    with pytest.raises(swgraph.GraphError) as e:
        g.value("fill.image", 0)
    text = str(e.value)
    assert "'src'" in text and "no size (64 x 0 px)" in text and "frame 0" in text and "\n" not in text, text


def test_an_error_quoting_a_value_of_several_lines_is_still_one_line(tmp_path):
    # (the loader fuzz at release size: a camera path's lines cut into an input's value)
    p = tmp_path / "g.yaml"
    p.write_text("frames: 0-1\nnodes:\n  a: {type: CheckerBoard}\n  c:\n    type: Over\n    B: \"a.image 0, 1,\\n  2, 3]\"\n"
                 "outputs: [c]\n")
    with pytest.raises(swgraph.GraphError) as e:
        swgraph.load(str(p))
    text = str(e.value)
    assert "is not a connection" in text and "g.yaml:6" in text and "\n" not in text, text
