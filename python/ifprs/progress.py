"""Progress display for long runs: simulated time, wall time, steps per
second and an ETA, as a bar in a terminal, as a live-updating line in
Jupyter, and off a terminal (a log file, a pipe) as a plain line every
``log_interval_s`` seconds of wall time, as long-running solvers' logs do.
No third-party dependency."""

from __future__ import annotations

import sys
import time
from typing import Optional, TextIO


def _in_notebook() -> bool:
    try:
        from IPython import get_ipython  # type: ignore

        shell = get_ipython()
        return shell is not None and shell.__class__.__name__ == "ZMQInteractiveShell"
    except Exception:
        return False


def _fmt_seconds(s: float) -> str:
    if s != s or s == float("inf"):
        return "--:--"
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h:d}:{m:02d}:{sec:02d}" if h else f"{m:02d}:{sec:02d}"


class Progress:
    """Progress of a run from ``t_start`` to ``t_end`` simulated seconds."""

    def __init__(
        self,
        t_start: float,
        t_end: float,
        *,
        steps_start: int = 0,
        stream: Optional[TextIO] = None,
        min_interval_s: float = 0.2,
        width: int = 28,
        log_interval_s: float = 10.0,
    ):
        self.t_start = t_start
        self.t_end = t_end
        self.stream = stream if stream is not None else sys.stderr
        self.min_interval_s = min_interval_s
        self.width = width
        self.wall0 = time.perf_counter()
        self.steps0: Optional[int] = steps_start
        self._last = 0.0
        self._handle = None
        self._notebook = _in_notebook()
        isatty = getattr(self.stream, "isatty", None)
        # a terminal redraws the bar in place; anything else gets whole lines, rarely
        self._terminal = bool(isatty()) if callable(isatty) else False
        self.log_interval_s = log_interval_s
        self._logged = False

    def line(self, t: float, steps: int) -> str:
        """The progress line for simulated time ``t`` after ``steps`` steps in total."""
        if self.steps0 is None:
            self.steps0 = steps
        wall = time.perf_counter() - self.wall0
        span = max(self.t_end - self.t_start, 1e-300)
        frac = min(max((t - self.t_start) / span, 0.0), 1.0)
        n = int(frac * self.width)
        bar = "#" * n + "-" * (self.width - n)
        rate = (steps - self.steps0) / wall if wall > 0 else 0.0
        eta = wall * (1 - frac) / frac if frac > 0 else float("inf")
        sim_per_wall = (t - self.t_start) / wall if wall > 0 else 0.0
        return (
            f"[{bar}] {100 * frac:5.1f}%  t = {t:.4g} / {self.t_end:.4g} s  wall {_fmt_seconds(wall)}  "
            f"{rate:.1f} steps/s  {sim_per_wall:.3g} sim-s/s  ETA {_fmt_seconds(eta)}"
        )

    def update(self, t: float, steps: int, force: bool = False) -> None:
        now = time.perf_counter()
        plain = not self._notebook and not self._terminal
        interval = self.log_interval_s if plain else self.min_interval_s
        if plain and not self._logged:
            interval = 0.0  # the first line at once: the log shows the run started
        if not force and now - self._last < interval:
            return
        self._last = now
        self._logged = True
        text = self.line(t, steps)
        if plain:
            self.stream.write(text + "\n")
            self.stream.flush()
        elif self._notebook:
            from IPython.display import display  # type: ignore

            if self._handle is None:
                self._handle = display(text, display_id=True)
            else:
                self._handle.update(text)
        else:
            self.stream.write("\r" + text)
            self.stream.flush()

    def close(self, t: float, steps: int) -> None:
        self.update(t, steps, force=True)
        if self._terminal and not self._notebook:
            self.stream.write("\n")
            self.stream.flush()
