"""Frame specs as compositors write them: ``1-20,30,40-60x2``."""
import glob
import os
import re

from .errors import GraphError

_PART = re.compile(r"^\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*(?:x\s*(\d+))?)?\s*$")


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
