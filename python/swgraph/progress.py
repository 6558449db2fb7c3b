"""Progress reporting: a bar on a terminal, plain lines in a log, nothing when quiet."""
import sys
import time


class ProgressPrinter:
    def __init__(self, stream=None, mode="auto", interval=1.0):
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "lines"
        self.mode = mode
        self.interval = interval
        self.start = time.monotonic()
        self.last = 0.0

    def __call__(self, node, frame, done, total, cached):
        if self.mode == "quiet":
            return
        now = time.monotonic()
        if done < total and now - self.last < (0.1 if self.mode == "bar" else self.interval):
            return
        self.last = now
        elapsed = max(now - self.start, 1e-9)
        rate = done / elapsed
        eta = (total - done) / rate if rate > 0 else 0.0
        status = f"{done}/{total} {node}@{frame} {rate:.1f} frames/s ETA {_clock(eta)}"
        if self.mode == "bar":
            width = 30
            filled = int(width * done / max(total, 1))
            self.stream.write("\r[" + "#" * filled + "." * (width - filled) + "] " + status + "\x1b[K")
            if done == total:
                self.stream.write("\n")
        else:
            self.stream.write(status + "\n")
        self.stream.flush()


def _clock(seconds):
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"
