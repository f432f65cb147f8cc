"""A minimal progress bar for long sweeps (stderr, only on a terminal)."""

from __future__ import annotations

import sys
import time


class Progress:
    """`with Progress(total, "sweep") as bar: bar.update(1)`. Quiet unless `enabled` is
    True, or `enabled` is None and stderr is a TTY."""

    def __init__(self, total: int, label: str = "", enabled: bool | None = None, stream=None):
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            enabled = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled, self.total, self.label = bool(enabled), max(int(total), 1), label
        self.done, self.t0 = 0, time.perf_counter()

    def __enter__(self):
        self._draw()
        return self

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        self._draw(note)

    def _draw(self, note: str = "") -> None:
        if not self.enabled:
            return
        frac = self.done / self.total
        width = 28
        filled = int(round(width * frac))
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else float("nan")
        eta_s = f"ETA {eta:5.0f}s" if frac > 0 and frac < 1 else f"{el:5.0f}s"
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} {eta_s} {note}"
        )
        self.stream.flush()

    def __exit__(self, *exc):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
        return False
