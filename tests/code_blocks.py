"""Run documentation code blocks as a reader pastes them: in order, in one fresh interpreter.

Shared by ``tests/test_readme.py`` (the README's Python blocks) and ``tests/test_docs.py`` (the docs
pages' Python blocks). Blocks of one group (one file) share one namespace named ``__main__``, as in an
interactive session, and one working folder of their own under ``work``; so a block may use what an
earlier block of its file defined or wrote, and nothing else. Each block must finish within
``limit_s`` seconds (long jobs belong in console blocks, which are not run).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

BLOCK_LIMIT_S = 60.0

# Runs in the child: each block compiled under its own name (tracebacks say which block), one namespace
# and one folder per group, and the seconds of each block printed as JSON on the last line.
DRIVER = """
import json, os, sys, time
blocks = json.load(open(sys.argv[1]))
namespaces = {}
seconds = []
for block in blocks:
    os.makedirs(block["folder"], exist_ok=True)
    os.chdir(block["folder"])
    namespace = namespaces.setdefault(block["group"], {"__name__": "__main__"})
    code = compile(block["code"], "<" + block["name"] + ">", "exec")
    t0 = time.perf_counter()
    exec(code, namespace)
    seconds.append(time.perf_counter() - t0)
    print(block["name"] + f" took {seconds[-1]:.1f} s", file=sys.stderr, flush=True)
print("SECONDS " + json.dumps(seconds))
"""


@dataclass(frozen=True)
class CodeBlock:
    """One runnable block.

    :param group: the file it comes from (e.g. ``"README.md"``): its namespace and its folder.
    :param name: how tracebacks and timings name it (e.g. ``"README.md python block 2"``).
    :param code: the code, dedented.
    """

    group: str
    name: str
    code: str


def group_folder(work: Path, group: str) -> Path:
    """The working folder of a group's blocks: ``work`` / the group with path separators made safe."""
    return work / re.sub(r"[^A-Za-z0-9_.-]", "_", group)


def run_blocks(blocks: list[CodeBlock], work: Path, limit_s: float = BLOCK_LIMIT_S) -> list[float]:
    """Run ``blocks`` in order in one fresh interpreter; fail on an error or on a block over ``limit_s``.

    :param blocks: the blocks, in the order a reader meets them.
    :param work: an empty folder; each group runs in :func:`group_folder` of it.
    :param limit_s: the most seconds one block may take.
    :return: the seconds each block took.
    """
    work.mkdir(parents=True, exist_ok=True)
    payload = [{**asdict(b), "folder": str(group_folder(work, b.group))} for b in blocks]
    spec = work / "blocks.json"
    spec.write_text(json.dumps(payload))
    result = subprocess.run([sys.executable, "-c", DRIVER, str(spec)], cwd=work, capture_output=True, text=True,
                            timeout=limit_s * len(blocks) + 120)
    assert result.returncode == 0, result.stderr[-4000:]
    seconds = json.loads(result.stdout.rsplit("SECONDS ", 1)[1])
    assert len(seconds) == len(blocks)
    slow = {b.name: round(s, 1) for b, s in zip(blocks, seconds) if s >= limit_s}
    assert not slow, f"blocks over {limit_s:.0f} s (block: seconds): {slow}"
    return seconds
