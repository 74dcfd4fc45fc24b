"""A progress bar with an ETA on stderr, shown only for runs longer than a few seconds."""

import sys
import time


class Progress:
    def __init__(self, total: int, label: str = "", delay: float = 2.0, stream=sys.stderr):
        self.total, self.label, self.delay, self.stream = total, label, delay, stream
        self.start = time.perf_counter()
        self.last = 0.0
        self.shown = False
        self.interval = 0.25 if stream.isatty() else 15.0  # a log file gets a line now and then
        self.end = "\r" if stream.isatty() else "\n"

    def update(self, done: int, note: str = "") -> None:
        now = time.perf_counter()
        elapsed = now - self.start
        if elapsed < self.delay or (now - self.last < self.interval and done < self.total):
            return
        self.last = now
        self.shown = True
        frac = done / max(self.total, 1)
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("inf")
        bar = "#" * int(30 * frac)
        self.stream.write(f"{self.label} [{bar:<30}] {100 * frac:5.1f}% {done}/{self.total} "
                          f"elapsed {_clock(elapsed)} eta {_clock(eta)} {note}   {self.end}")
        self.stream.flush()

    def close(self) -> None:
        if self.shown and self.end == "\r":
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    if seconds == float("inf"):
        return "--:--"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"
