"""Progress that reads well in a terminal and in a log file.

:func:`progress_bar` returns tqdm's bar when its stream (stderr by default, as tqdm's) is a
terminal, and a :class:`PlainProgress` otherwise: one plain line every ``every_percent`` percent
of the total (5 by default) or every ``every_seconds`` seconds (60), whichever comes first, and
never a carriage return, so a log of a 6000-frame run holds about twenty short lines instead of
one line of thousands of redraws. Both offer the calls the commands use: ``update(n)``,
``set_postfix(**values)``, ``write(text)`` and ``close()``.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Optional, TextIO


def is_terminal(stream) -> bool:
    """Whether ``stream`` is attached to a terminal (False for files, pipes and captures)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def progress_bar(total: Optional[int] = None, initial: int = 0, desc: str = "",
                 unit: str = "it", disable: bool = False, file: Optional[TextIO] = None,
                 **tqdm_kwargs):
    """tqdm's bar on a terminal, :class:`PlainProgress` lines elsewhere (see module docstring).

    Args:
        total, initial, desc, unit: as tqdm's (``total`` None: count only, lines by time).
        disable: show nothing (either kind).
        file: the stream written to (default ``sys.stderr``, read when called).
        tqdm_kwargs: passed to tqdm only (e.g. ``dynamic_ncols=True``).
    """
    stream = sys.stderr if file is None else file
    if disable or is_terminal(stream):
        from tqdm.auto import tqdm
        return tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=disable,
                    file=stream, **tqdm_kwargs)
    return PlainProgress(total=total, initial=initial, desc=desc, unit=unit, file=stream)


def _clock_text(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class PlainProgress:
    """Progress as plain lines (see module docstring).

    A line is printed when the count enters a new ``every_percent`` band of ``total`` (one line
    however many bands an update crosses), when ``every_seconds`` have passed since the last
    line, and at :meth:`close` if the count moved since the last line. Format::

        <desc>: <n>/<total> <unit> (<pct>%), <rate> <unit>/s, elapsed <m:ss>, eta <m:ss>[, k=v …]

    Args:
        total: the count at completion (None: unknown; lines by time only, without % and eta).
        initial: the count at the start (a resumed run); rates count from it.
        desc, unit: the line's label and the counted thing.
        file: the stream (default ``sys.stderr``).
        every_percent, every_seconds: the line intervals (``every_seconds`` None: by percent only).
        clock: seconds, monotonic (tests pass a fake one).
    """

    def __init__(self, total: Optional[int] = None, initial: int = 0, desc: str = "",
                 unit: str = "it", file: Optional[TextIO] = None, every_percent: float = 5.0,
                 every_seconds: Optional[float] = 60.0,
                 clock: Callable[[], float] = time.monotonic):
        if not every_percent > 0:
            raise ValueError(f"every_percent must be > 0, got {every_percent!r}")
        self.total = total if total else None
        self.n = self.initial = int(initial)
        self.desc, self.unit = desc, unit
        self.file = file
        self.every_percent, self.every_seconds = float(every_percent), every_seconds
        self.clock = clock
        self.start = self.last_time = clock()
        self.last_band = self._band(self.n)
        self.last_n = self.n
        self.postfix: dict = {}
        self.lines = 0
        self.closed = False

    def _band(self, n: int) -> int:
        if self.total is None:
            return 0
        return math.floor(100.0 * min(n, self.total) / self.total / self.every_percent + 1e-9)

    def _stream(self) -> TextIO:
        return sys.stderr if self.file is None else self.file

    def _emit(self, text: str) -> None:
        stream = self._stream()
        stream.write(text + "\n")
        stream.flush()

    def line(self) -> str:
        """The progress line for the current count (see the class docstring)."""
        elapsed = max(self.clock() - self.start, 0.0)
        done = self.n - self.initial
        rate = done / elapsed if elapsed > 0 else float("nan")
        head = f"{self.desc}: " if self.desc else ""
        if self.total is not None:
            pct = 100.0 * self.n / self.total
            text = f"{head}{self.n}/{self.total} {self.unit} ({pct:.0f}%)"
        else:
            text = f"{head}{self.n} {self.unit}"
        text += f", {rate:.3g} {self.unit}/s, elapsed {_clock_text(elapsed)}"
        if self.total is not None and self.n < self.total and rate > 0 and math.isfinite(rate):
            text += f", eta {_clock_text((self.total - self.n) / rate)}"
        for k, v in self.postfix.items():
            text += f", {k}={v}"
        return text

    def _print_line(self) -> None:
        self._emit(self.line())
        self.lines += 1
        self.last_time, self.last_n, self.last_band = self.clock(), self.n, self._band(self.n)

    def update(self, n: int = 1) -> None:
        """Add ``n`` to the count; print a line if a percent band or the time interval is due."""
        if self.closed:
            return
        self.n += int(n)
        band_due = self._band(self.n) > self.last_band
        time_due = (self.every_seconds is not None
                    and self.clock() - self.last_time >= self.every_seconds)
        if band_due or time_due:
            self._print_line()

    def set_postfix(self, ordered_dict: Optional[dict] = None, refresh: bool = True,
                    **values) -> None:
        """Values shown at the end of the following lines (tqdm's signature; nothing printed)."""
        self.postfix = {**(ordered_dict or {}), **values}

    def set_description(self, desc: str = "", refresh: bool = True) -> None:
        """Change the line's label."""
        self.desc = desc

    def write(self, text: str, file: Optional[TextIO] = None, end: str = "\n") -> None:
        """Print ``text`` as its own line (tqdm.write's role)."""
        stream = self._stream() if file is None else file
        stream.write(text + end)
        stream.flush()

    def refresh(self) -> None:
        """Nothing to redraw (tqdm compatibility)."""

    def close(self) -> None:
        """Print a last line if the count moved since the last one; later calls do nothing."""
        if self.closed:
            return
        if self.n != self.last_n:
            self._print_line()
        self.closed = True

    def __enter__(self) -> "PlainProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
