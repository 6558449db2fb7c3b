import pytest

from swgraph import GraphError, parse_frames
from swgraph.frames import parse_range


def test_compositor_frame_specs():
    assert parse_frames("1-5,30,40-46x2") == [1, 2, 3, 4, 5, 30, 40, 42, 44, 46]
    assert parse_frames("7") == [7]
    assert parse_frames(" 3 - 4 ") == [3, 4]
    assert parse_frames("-3--1") == [-3, -2, -1]
    assert parse_frames("5,1-6") == [5, 1, 2, 3, 4, 6]  # order kept, no repeats


@pytest.mark.parametrize("bad", ["", "1-", "a-b", "5-1", "1-10x0", "1,,2", "1-5y2"])
def test_bad_specs_say_what_does_not_parse(bad):
    with pytest.raises(GraphError) as e:
        parse_frames(bad)
    assert "frame spec" in str(e.value)


def test_a_range_is_one_run():
    assert parse_range("0-169") == (0, 169)
    with pytest.raises(GraphError):
        parse_range("1-3,9")
