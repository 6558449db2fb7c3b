"""Frame specs as compositors write them: ``1-20,30,40-60x2``."""
import glob
import os
import re

from .errors import GraphError

_PART = re.compile(r"^\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*(?:x\s*(\d+))?)?\s*$")

# The most frames one run takes (about 11 hours at 24 frames/s), and the frame numbers the C++ core holds:
# a range is counted before it is listed, so a typo of a few digits is an error, not a hang.
MAX_FRAMES = 1_000_000
FRAME_LIMIT = 2**31 - 1


def check_range(first, last, what, count=None):
    """GraphError unless first..last holds frame numbers the core takes and count (default: all of them)
    frames are few enough for one run."""
    for f in (first, last):
        if not -FRAME_LIMIT <= f <= FRAME_LIMIT:
            raise GraphError(f"{what}: frame {f} is beyond the frame numbers swgraph holds (+-{FRAME_LIMIT})",
                             port="frames")
    count = last - first + 1 if count is None else count
    if count > MAX_FRAMES:
        raise GraphError(f"{what}: {count} frames; a run takes at most {MAX_FRAMES:,} (run the range in parts)",
                         port="frames")


def parse_frames(spec):
    """Frames in the order written, without repeats. Raises GraphError if it does not parse."""
    if isinstance(spec, int) and not isinstance(spec, bool):
        return [spec]
    text = str(spec)
    frames, seen = [], set()
    for part in text.split(","):
        m = _PART.match(part)
        if not m:
            raise GraphError(f"frame spec '{text}' does not parse at '{part.strip()}' "
                             "(write frames as 1-20,30,40-60x2)", port="frames")
        first = int(m.group(1))
        last = int(m.group(2)) if m.group(2) is not None else first
        step = int(m.group(3)) if m.group(3) else 1
        if step < 1 or last < first:
            raise GraphError(f"frame spec '{text}': '{part.strip()}' is an empty range", port="frames")
        check_range(first, last, f"frame spec '{text}'", len(frames) + (last - first) // step + 1)
        for f in range(first, last + 1, step):
            if f not in seen:
                seen.add(f)
                frames.append(f)
    return frames


def parse_range(spec):
    """A graph's frame range, 'first-last' (or one frame)."""
    frames = parse_frames(spec)
    first, last = min(frames), max(frames)
    if len(frames) != last - first + 1:
        raise GraphError(f"a graph's frame range is one run of frames, like 1-170, not '{spec}'", port="frames")
    return first, last


def format_range(first, last):
    return str(first) if first == last else f"{first}-{last}"


def sequence_frames(pattern):
    """The frame numbers of the files on disk that match an image sequence's path (#### or %04d for the frame)."""
    m = re.search(r"#+|%0?(\d*)d", pattern)
    if not m:
        return []
    head, tail = pattern[:m.start()], pattern[m.end():]
    width = len(m.group(0)) if m.group(0).startswith("#") else int(m.group(1) or 1)
    number = re.compile(re.escape(head) + r"(-?\d+)" + re.escape(tail) + "$")
    frames = []
    for f in glob.glob(glob.escape(head) + "*" + glob.escape(tail)):
        found = number.match(f)
        if found and len(found.group(1).lstrip("-")) >= width:
            frames.append(int(found.group(1)))
    return sorted(set(frames))
