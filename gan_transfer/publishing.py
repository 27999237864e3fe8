"""Publishing: writing into the published results (``benchmarks/results/``) or into the package's own records.

Every command that can write there (``benchmark``, ``demo``, ``tune``, ``tune-baselines``) refuses to unless it
is given ``--publish`` (``publish=True`` in the API): a user reproducing a result writes under ``runs/`` and
compares with the published figures (``gan-transfer benchmark ... --compare benchmarks/results/<name>``), so a
published file changes only when a maintainer means it to. The published places are
:func:`published_roots`: the checkout's ``benchmarks/results/`` (when the package runs from a checkout) and the
package's own folder (``gan_transfer/``: the shipped priors and their selection records in
``prior/pretrained/``, the tuned baselines' record ``benchmark/tuned_baselines.json``). This module needs
nothing but the standard library.
"""

from __future__ import annotations

import os
from pathlib import Path

#: the one flag that lets a command write into a published place
PUBLISH_FLAG = "--publish"


def published_roots() -> list[Path]:
    """The folders whose files are published: the checkout's ``benchmarks/results/`` (if this is a checkout)
    and the package's own folder.

    :return: absolute, resolved paths.
    """
    package = Path(__file__).resolve().parent
    roots = [package]
    results = package.parent / "benchmarks" / "results"
    if results.is_dir():
        roots.insert(0, results)
    return roots


def published_root(path: str | os.PathLike) -> Path | None:
    """The published folder ``path`` lies in (itself or below), or ``None``.

    :param path: a file or folder (it need not exist; symbolic links are followed where they exist).
    :return: the root of :func:`published_roots` that holds it.
    """
    target = Path(os.path.abspath(path)).resolve()
    for root in published_roots():
        if target == root or root in target.parents:
            return root
    return None


def check_publish(path: str | os.PathLike, publish: bool, what: str) -> None:
    """Refuse to write ``path`` into a published place unless ``publish`` is set.

    :param path: the file or folder about to be written.
    :param publish: the caller's ``--publish``.
    :param what: what the path is, for the message (``"--out"``).
    :raises ValueError: ``path`` is published and ``publish`` is false; the message names the root, the flag and
        where to write instead.
    """
    if not isinstance(publish, bool):
        raise ValueError(f"publish is {publish!r}; expected True or False")
    root = published_root(path)
    if root is not None and not publish:
        kind = "the published results" if root.name == "results" else "the package's own files"
        raise ValueError(f"{what} {str(path)!r} is inside {kind} ({root}); writing there is publishing. Write under "
                         f"runs/ instead (and compare with --compare), or pass {PUBLISH_FLAG} to replace the "
                         "published files")
