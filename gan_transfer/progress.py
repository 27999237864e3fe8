"""Progress of the long commands: lines on stderr, silenced by ``--quiet``.

The convention is SB3's and tqdm's: progress (bars and stage lines) goes to stderr, results to stdout, so
``gan-transfer ... > results.txt`` keeps only the results, and ``--quiet`` turns the progress off. A
:class:`ProgressLog` is ``print``-like (it can be passed wherever the package takes a ``log=`` callable); each
line carries the command's name and the time since it started::

    gan-transfer train-family-prior [0:12] LavaCrossingS9N1 9x9: training masks of 1000 layouts
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


def format_elapsed(seconds: float) -> str:
    """``seconds`` as tqdm writes an interval: ``m:ss``, or ``h:mm:ss`` from an hour."""
    s = int(max(0.0, seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class ProgressLog:
    """A command's progress lines on stderr (or ``stream``), none when disabled.

    :param command: the command's name, heading every line (e.g. ``"train-family-prior"``).
    :param enabled: ``False`` (``--quiet``): print nothing.
    :param stream: where the lines go (default ``sys.stderr``, read when a line is written).
    """

    def __init__(self, command: str, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.command = command
        self.enabled = bool(enabled)
        self.stream = stream
        self.start = time.perf_counter()

    def __call__(self, text: str) -> None:
        """Write one progress line (flushed: a pipe or a log file shows it at once)."""
        if not self.enabled:
            return
        stream = sys.stderr if self.stream is None else self.stream
        print(f"gan-transfer {self.command} [{format_elapsed(time.perf_counter() - self.start)}] {text}",
              file=stream, flush=True)

    def bar(self, total: int, desc: str, unit: str = "it", **kwargs: Any) -> Any:
        """A tqdm bar on the same stream, disabled with the log (use it as a context manager)."""
        from tqdm.auto import tqdm

        stream = sys.stderr if self.stream is None else self.stream
        return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not self.enabled, leave=False,
                    mininterval=1.0, **kwargs)


def progress_log(log: Any) -> Any:
    """``log`` as a callable: a given one as is, ``None`` as one that prints nothing."""
    return log if log is not None else _silent


def _silent(text: str) -> None:
    """A ``log`` that prints nothing."""
