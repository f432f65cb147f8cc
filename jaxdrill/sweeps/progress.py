"""Progress of long sweeps through tqdm: a bar over points with rate and ETA.

- On a terminal (stderr a TTY): tqdm's bar, redrawn in place.
- In a notebook (with ipywidgets): `tqdm.auto`'s widget.
- Elsewhere (a log file, a pipe, CI): plain lines, one when 10 % more points are done or
  every 10 s, whichever comes first, and one at the end.
- `enabled=False`: nothing at all.

A header line saying what is swept (`header=`) is written before the first point starts.
"""

from __future__ import annotations

import sys
import time

__all__ = ["LINE_FRACTION", "LINE_INTERVAL_S", "Progress"]

LINE_INTERVAL_S = 10.0  # s between plain progress lines (non-terminal streams)
LINE_FRACTION = 0.10  # a plain line whenever this fraction of the points more is done
_now = time.monotonic  # the clock of the plain lines (tests replace it)


class _Lines:
    """A file-like wrapper for tqdm on a stream that is not a terminal: each of tqdm's
    carriage-return redraws becomes one plain line."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, s):
        text = s.replace("\r", "").replace("\x1b[A", "").strip()
        if text:
            self.stream.write(text + "\n")

    def flush(self):
        getattr(self.stream, "flush", lambda: None)()


class Progress:
    """`with Progress(total, "sweep", header="...") as bar: bar.update(n_points)`.

    `total`: points; `enabled`: None (default) shows progress (a bar on a terminal or in a
    notebook, plain lines elsewhere), False writes nothing; `stream`: default stderr."""

    def __init__(self, total: int, label: str = "", enabled: bool | None = None, stream=None,
                 header: str | None = None, unit: str = " points"):
        self.enabled = enabled is not False
        self.total, self.label, self.header, self.unit = max(int(total), 1), label, header, unit
        self.explicit_stream = stream is not None
        self.stream = sys.stderr if stream is None else stream
        self.bar, self.plain = None, False
        self._last_line_n, self._last_line_t = 0, 0.0

    def _is_tty(self) -> bool:
        return bool(getattr(self.stream, "isatty", lambda: False)())

    def __enter__(self):
        if not self.enabled:
            return self
        if self.header:
            self.stream.write(self.header + "\n")
            getattr(self.stream, "flush", lambda: None)()
        kw = {"total": self.total, "desc": self.label, "unit": self.unit, "dynamic_ncols": True, "smoothing": 0.1}
        if self._is_tty():
            from tqdm import tqdm

            self.bar = tqdm(file=self.stream, mininterval=0.5, **kw)
        elif not self.explicit_stream and _in_notebook():
            from tqdm.auto import tqdm

            self.bar = tqdm(**kw)
        else:
            from tqdm import tqdm

            # Plain lines: tqdm formats them (rate, ETA); we decide when (every LINE_FRACTION
            # of the points or LINE_INTERVAL_S seconds), so its own timer never redraws.
            self.plain = True
            self.bar = tqdm(file=_Lines(self.stream), mininterval=float("inf"), maxinterval=float("inf"),
                            miniters=0, ncols=100, ascii=True, **kw)
            self._last_line_t = _now()
        return self

    def update(self, n: int = 1) -> None:
        """`n` more points are done."""
        if self.bar is None:
            return
        self.bar.update(n)
        if self.plain:
            now = _now()
            done = self.bar.n
            if (done - self._last_line_n >= LINE_FRACTION * self.total or now - self._last_line_t >= LINE_INTERVAL_S) \
                    and done < self.total:
                self.bar.refresh()
                self._last_line_n, self._last_line_t = done, now

    def __exit__(self, *exc):
        if self.bar is not None:
            if self.plain:  # the final line (points done, elapsed time, rate), once
                if self.bar.n != self._last_line_n:
                    self.bar.refresh()
                self.bar.leave = False
            self.bar.close()
            self.bar = None
        return False


def _in_notebook() -> bool:
    """Whether we run in a Jupyter kernel with ipywidgets (where tqdm.auto draws a widget;
    without ipywidgets the kernel gets the plain lines)."""
    import importlib.util

    ipython = sys.modules.get("IPython")
    if ipython is None or importlib.util.find_spec("ipywidgets") is None:
        return False
    try:
        shell = ipython.get_ipython()
        return shell is not None and "IPKernelApp" in shell.config
    except (AttributeError, TypeError):
        return False
