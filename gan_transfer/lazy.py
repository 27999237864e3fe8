"""Lazy exports of a package: names imported from their modules on first use (module ``__getattr__``).

``gan_transfer.prior`` and ``gan_transfer.benchmark`` export this way so that building the command line's parser
(which imports those packages' light modules) never imports torch, numba or matplotlib. Standard library only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(package: str, exports: dict[str, str],
                 namespace: dict[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package that exports ``exports`` lazily.

    :param package: the package's name (``__name__``), for the error message.
    :param exports: exported name -> the module that defines it.
    :param namespace: the package's ``globals()``: a name, once imported, is stored there so that later look-ups
        skip ``__getattr__``.
    :return: ``(__getattr__, __dir__)``, to assign at the package's top level.
    """

    def __getattr__(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(exports[name]), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports})

    return __getattr__, __dir__
