"""Helpers shared by the CLI fuzz and locking tests: a clear-error check and a process that holds a folder's lock."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import pytest

#: a Python script that takes a folder's lock (argv[1]), says "locked" and holds it for a minute
HOLD_LOCK = r"""
import sys, time
from gan_transfer.locking import acquire_folder
acquire_folder(sys.argv[1], "test folder")
print("locked", flush=True)
time.sleep(60)
"""


def unclear_error(main: Callable[[Sequence[str]], int], argv: Sequence[str], pattern: str,
                  capsys: pytest.CaptureFixture, seconds: float = 3.0) -> tuple | None:
    """Run a command that must fail clearly; ``None`` if it did (rc 2, an argparse error naming ``pattern``, no
    traceback, within ``seconds``), else ``(rc, seconds taken, the last line of stderr)``."""
    t0 = time.perf_counter()
    rc = main(list(argv))
    took = time.perf_counter() - t0
    err = capsys.readouterr().err
    if rc != 2 or pattern not in err or "Traceback" in err or f"gan-transfer {argv[0]}: error" not in err \
            or took > seconds:
        return rc, round(took, 2), err.strip().splitlines()[-1:]
    return None
