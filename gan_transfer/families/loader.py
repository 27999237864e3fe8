"""Resolve ``--family``: a registered name, or ``FILE.py:NAME``, a family defined in a file of the user's.

A family read from a file is code the user chose to run: the file is executed as a module. So it is taken only
from a command line or the API (:func:`resolve_family` with ``allow_file=True``, which command-line tools call
once, at the top), never from a config file, a results folder, a record or a checkpoint: a name read from one of
those goes through :func:`resolve_registered`, which refuses ``FILE.py:NAME``, and
:func:`~gan_transfer.families.registry.get_family` does not accept it either. The path is used as given (relative
to the current directory only because the user wrote it so); the package's own example is found by
:func:`gan_transfer.benchmark.families.resolve_family` in the repository, never in the current directory.
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

from gan_transfer.families.base import TaskFamily
from gan_transfer.families.registry import get_family

#: the help of every ``--family`` option
FAMILY_HELP = ("task family: a registered name (FrozenLake, LavaCrossingS9N2, ...) or FILE.py:NAME, a TaskFamily "
               "subclass or instance defined in a Python file (the file is run: only name a file you trust)")
#: a family's name becomes a folder and file name (``<out>/<name>_<size>``, ``family_<name>``): letters, digits,
#: ``_``, ``-`` and ``.`` only, not starting with a dot, so that no name can leave the output folder
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")
#: the largest family file read (a Python source; a bigger one is not a family definition)
MAX_FAMILY_FILE_BYTES = 16 << 20


def check_family_name(name: object, where: str = "task family") -> str:
    """A family's name, checked to be safe in a path (:data:`SAFE_NAME`).

    :param name: the name.
    :param where: what is named, for the error.
    :raises ValueError: a name that is not a string or could name another folder (``../x``, ``a/b``, empty).
    """
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name):
        raise ValueError(f"{where}: name {name!r} is not safe in a path; a family's name is 1-100 letters, digits, "
                         "'_', '-' or '.', not starting with '.'")
    return name


def load_family_file(spec: str) -> TaskFamily:
    """The family ``NAME`` of ``FILE.py`` (a :class:`TaskFamily` subclass, built with no arguments, or an instance).

    :param spec: ``"path/to/file.py:Name"``.
    :raises ValueError: for a spec without ``:NAME``, a missing or non-``.py`` file, a file that fails to run, a
        missing name, a name that is not a task family, a class that cannot be built without arguments or whose
        attributes fail or break the contract, or a family name unsafe in a path.
    """
    path_text, sep, name = spec.rpartition(":")
    if not sep or not path_text or not name.isidentifier():
        raise ValueError(f"family {spec!r}: expected FILE.py:NAME (NAME a Python identifier)")
    module = load_family_module(path_text, f"family {spec!r}")
    path = Path(path_text)
    if not hasattr(module, name):
        raise ValueError(f"family {spec!r}: {path} defines no {name!r}")
    obj = getattr(module, name)
    if isinstance(obj, type) and issubclass(obj, TaskFamily):
        try:  # the user's constructor is user code: any failure is the file's
            obj = obj()
        except Exception as err:
            raise ValueError(f"family {spec!r}: {name}() failed (a family class is built with no arguments): "
                             f"{type(err).__name__}: {err}") from err
    if not isinstance(obj, TaskFamily):
        raise ValueError(f"family {spec!r}: {name} is a {type(obj).__name__}, not a TaskFamily subclass or instance")
    check_contract(obj, f"family {spec!r}")
    return obj


def load_family_module(path_text: str, where: str = "family file") -> ModuleType:
    """Run a family file as the module ``gan_transfer_user_family_<its sha256>`` (kept: pickling finds its classes
    by that name, as the benchmark's worker processes do, which run the same file again). The same file with the same
    bytes, run already, is not run again: its module is returned, so every instance made from it has one class.

    :param path_text: the file.
    :param where: what is named in an error.
    :raises ValueError: a missing, non-``.py`` or too large file, or one that fails to run.
    """
    path = Path(path_text)
    if path.suffix != ".py" or not path.is_file():
        raise ValueError(f"{where}: {path} is not a Python file")
    if path.stat().st_size > MAX_FAMILY_FILE_BYTES:
        raise ValueError(f"{where}: {path} holds {path.stat().st_size:,} bytes; a family file holds at most "
                         f"{MAX_FAMILY_FILE_BYTES:,}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    module_name = f"gan_transfer_user_family_{digest}"
    loaded = sys.modules.get(module_name)
    if loaded is not None and Path(getattr(loaded, "__file__", "")).resolve() == path.resolve():
        return loaded  # the same bytes at the same path, run already: its classes stay the ones instances have
    module_spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_name] = module  # dataclasses and pickling look the module up by name
    try:
        module_spec.loader.exec_module(module)
    except (Exception, SystemExit) as err:  # a file that calls sys.exit() is a failed file too
        del sys.modules[module_name]
        raise ValueError(f"{where}: running {path} failed: {type(err).__name__}: {err}") from err
    return module


def check_contract(family: TaskFamily, where: str) -> None:
    """The class attributes every stage reads (name, tiles, sizes, n_actions, version), read once here where a
    failure is the family's: a property that raises, a wrong type or an unsafe name is a ValueError naming
    ``where``."""
    try:
        name, tiles, sizes, n_actions = family.name, family.tiles, family.sizes, family.n_actions
    except Exception as err:
        raise ValueError(f"{where}: reading its name, tiles, sizes or n_actions failed: "
                         f"{type(err).__name__}: {err}") from err
    if not name or not sizes or not tiles or isinstance(n_actions, bool) or not isinstance(n_actions, int) \
            or n_actions < 1:
        raise ValueError(f"{where}: a TaskFamily must set name, tiles, sizes and n_actions (at least 1)")
    check_family_name(name, where)
    if not isinstance(sizes, tuple) or not all(isinstance(s, int) and not isinstance(s, bool) and 2 <= s <= 64
                                               for s in sizes):
        raise ValueError(f"{where}: sizes is {sizes!r}; expected a tuple of integer sides in 2..64")
    if not hasattr(tiles, "keys") or not all(isinstance(t, str) and len(t) == 1 for t in tiles.keys()):
        raise ValueError(f"{where}: tiles is {tiles!r}; expected a mapping of one-letter tiles to their meanings")
    from gan_transfer.families.identity import check_version

    try:
        check_version(family)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


def resolve_registered(text: str) -> TaskFamily:
    """A family named in a file (a results folder's ``config.json``, a record, a checkpoint): registered names
    only, so that no file can name code to run.

    :raises ValueError: for ``FILE.py:NAME`` (name it on the command line) or an unknown name.
    """
    return resolve_family(text, allow_file=False)


def resolve_family(text: str, allow_file: bool = True) -> TaskFamily:
    """``--family``'s value: a registered name, or ``FILE.py:NAME`` (:func:`load_family_file`).

    :param text: the name.
    :param allow_file: whether ``FILE.py:NAME`` may be run: ``True`` only for what the user typed (a command line,
        an API call), ``False`` for a name read from a file.
    :raises ValueError: an unknown name, a file family where ``allow_file`` is false, a bad family file.
    """
    if not isinstance(text, str):
        raise ValueError(f"a task family's name must be a string; got {type(text).__name__}")
    if ":" in text or text.endswith(".py"):
        if not allow_file:
            raise ValueError(f"task family {text!r} names a file; a family file runs code, so it is taken only from "
                             "the command line (--family FILE.py:NAME) or the API, never from a file")
        return load_family_file(text)
    return get_family(text)
