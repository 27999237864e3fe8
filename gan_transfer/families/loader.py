"""Resolve ``--family``: a registered name, or ``FILE.py:NAME``, a family defined in a file of the user's.

A family read from a file is code the user chose to run: the file is executed as a module. So it is taken only
from a command line (:func:`resolve_family`, which command-line tools call once, at the top), never from a
config file, a record or a checkpoint, and :func:`~gan_transfer.families.registry.get_family` does not accept it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

from gan_transfer.families.base import TaskFamily
from gan_transfer.families.registry import get_family

#: the help of every ``--family`` option
FAMILY_HELP = ("task family: a registered name (FrozenLake, LavaCrossingS9N2, ...) or FILE.py:NAME, a TaskFamily "
               "subclass or instance defined in a Python file (the file is run: only name a file you trust)")


def load_family_file(spec: str) -> TaskFamily:
    """The family ``NAME`` of ``FILE.py`` (a :class:`TaskFamily` subclass, built with no arguments, or an instance).

    :param spec: ``"path/to/file.py:Name"``.
    :raises ValueError: for a spec without ``:NAME``, a missing or non-``.py`` file, a file that fails to run, a
        missing name, or a name that is not a task family.
    """
    path_text, sep, name = spec.rpartition(":")
    if not sep or not path_text or not name.isidentifier():
        raise ValueError(f"family {spec!r}: expected FILE.py:NAME (NAME a Python identifier)")
    path = Path(path_text)
    if path.suffix != ".py" or not path.is_file():
        raise ValueError(f"family {spec!r}: {path} is not a Python file")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    module_name = f"gan_transfer_user_family_{digest}"
    module_spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_name] = module  # dataclasses and pickling look the module up by name
    try:
        module_spec.loader.exec_module(module)
    except Exception as err:
        del sys.modules[module_name]
        raise ValueError(f"family {spec!r}: running {path} failed: {type(err).__name__}: {err}") from err
    if not hasattr(module, name):
        raise ValueError(f"family {spec!r}: {path} defines no {name!r}")
    obj = getattr(module, name)
    if isinstance(obj, type) and issubclass(obj, TaskFamily):
        obj = obj()
    if not isinstance(obj, TaskFamily):
        raise ValueError(f"family {spec!r}: {name} is a {type(obj).__name__}, not a TaskFamily subclass or instance")
    if not obj.name or not obj.sizes or obj.n_actions < 1 or not obj.tiles:
        raise ValueError(f"family {spec!r}: a TaskFamily must set name, tiles, sizes and n_actions")
    return obj


def resolve_family(text: str) -> TaskFamily:
    """``--family``'s value: a registered name, or ``FILE.py:NAME`` (:func:`load_family_file`)."""
    if ".py:" in text:
        return load_family_file(text)
    return get_family(text)
