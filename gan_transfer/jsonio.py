"""Reading JSON from untrusted files: bounded size, bounded nesting, and a ``ValueError`` naming the source.

Every JSON the package reads (a prior's metadata, an agent zip's data, a dataset's config, a
benchmark's result files) goes through :func:`parse_json` or :func:`read_json`, so a truncated,
malformed, huge or deeply nested file is refused with one clear error instead of a
``JSONDecodeError``, a ``RecursionError`` or an unbounded read. This module needs nothing but the
standard library.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

#: deepest nesting of arrays/objects accepted; the package's own files stay below 10
MAX_JSON_DEPTH = 64
#: largest JSON file read by default (the package's own are a few kB to a few MB)
MAX_JSON_BYTES = 64 * 1024 * 1024


def _depth(value: Any) -> int:
    """Nesting depth of a parsed JSON value (iterative, so it cannot itself recurse too deep)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            deepest = max(deepest, depth)
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            deepest = max(deepest, depth)
            stack.extend((v, depth + 1) for v in item)
    return deepest


def _refuse_constant(name: str) -> None:
    raise ValueError(f"non-standard JSON constant {name}")


def parse_json(text: str | bytes, source: str, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse JSON text from an untrusted source.

    :param text: the JSON text (bytes are decoded as UTF-8).
    :param source: what the text is (a file name, ``"agent.zip:data"``), named in every error.
    :param max_depth: the deepest nesting of arrays and objects accepted.
    :return: the parsed value.
    :raises ValueError: the text is not UTF-8, not JSON, uses ``NaN``/``Infinity``, or nests deeper
        than ``max_depth``.
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{source} is not UTF-8 text: {err}") from None
    try:
        value = json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise ValueError(f"{source} nests JSON arrays or objects too deeply (limit {max_depth})") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{source} is not valid JSON: {err}") from None
    except ValueError as err:
        raise ValueError(f"{source} is not valid JSON: {err}") from None
    if _depth(value) > max_depth:
        raise ValueError(f"{source} nests JSON arrays or objects too deeply (limit {max_depth})")
    return value


def read_json(
    path: str | os.PathLike,
    what: str = "JSON file",
    max_bytes: int = MAX_JSON_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    expect: type | None = dict,
) -> Any:
    """Read a JSON file from disk, refusing one that is too large before reading it.

    :param path: the file.
    :param what: what the file is, for error messages (``"prior metadata"``).
    :param max_bytes: the largest file accepted.
    :param max_depth: the deepest nesting accepted.
    :param expect: the type the top-level value must have (``None``: any).
    :return: the parsed value.
    :raises FileNotFoundError: the file does not exist.
    :raises ValueError: the file is too large, not JSON, too deeply nested or of the wrong type.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{what} {p} does not exist")
    size = p.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{what} {p} is {size} bytes, over the {max_bytes}-byte limit")
    with open(p, "rb") as fh:
        data = fh.read(max_bytes + 1)  # bounded even if the file grew after the size was checked
    if len(data) > max_bytes:
        raise ValueError(f"{what} {p} is over the {max_bytes}-byte limit")
    value = parse_json(data, f"{what} {p}", max_depth=max_depth)
    if expect is not None and not isinstance(value, expect):
        raise ValueError(f"{what} {p} must hold a JSON {expect.__name__}, got {type(value).__name__}")
    return value
