"""A task family's identity: what names it in configuration hashes, tuned records, datasets and layout priors.

:meth:`TaskFamily.describe() <gan_transfer.families.base.TaskFamily.describe>` is :func:`identity`: the family's
name, its class, its parameters, its declared :attr:`~gan_transfer.families.base.TaskFamily.version`, the sha256 of
the layouts it draws (:func:`layouts_sha256`: seeds ``0 .. IDENTITY_DRAWS - 1`` at every size it supports up to
:data:`IDENTITY_MAX_SIZE`, or its smallest size when it has none that small) and which class's
``conditional_sampler`` gives its posterior draws (:func:`sampler_identity`). It never reads a file: a comment
added to a family's source changes nothing, while a change of its generator shows in the layouts' digest and a
change of its rules, knowledge rule or sampler is declared by bumping its version.

Until this identity, ``describe()`` held the sha256 of the family's source file (``source_sha256``) and, for a
family read from a file, a class module named after that file's digest. Those are *legacy identities*
(:func:`legacy_identity` computes one from the source as it is now). :data:`MAP_FILE` records, for every shipped
family, its legacy identity beside its identity, and the old and new configuration hash of every published row
(``benchmarks/migrate_family_hashes.py`` writes it); :func:`same_family` accepts a legacy identity the map pairs
with the family's identity today, so a results folder, tuned record, dataset or prior made before the change is
still the family's. Anything else that names the family differently is an error naming both identities
(:func:`check_identity`), never silently used or ignored.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gan_transfer.families.base import TaskFamily

#: layouts drawn per size for the layouts' digest (seeds ``0 .. IDENTITY_DRAWS - 1``)
IDENTITY_DRAWS = 4
#: the largest size the digest draws at (larger ones cost more and add little: one generator draws them all)
IDENTITY_MAX_SIZE = 16
#: the module-name prefix :func:`gan_transfer.families.loader.load_family_file` gives a family file's module
FILE_MODULE_PREFIX = "gan_transfer_user_family_"
#: how a class defined in a family file is named (its file's name and folder are not its identity)
FILE_CLASS_PREFIX = "file:"
#: the legacy identities of the shipped families and the published rows' old -> new configuration hashes
MAP_FILE = Path(__file__).resolve().with_name("identity_map.json")
MAP_FORMAT = "gan_transfer.family_identity_map"
MAP_FORMAT_VERSION = 1
#: the command that migrates results folders, records and priors made under a legacy identity
MIGRATE_COMMAND = "python benchmarks/migrate_family_hashes.py FOLDER..."


def class_name(cls: type) -> str:
    """A family class's name in its identity: ``module.qualname``, or ``file:qualname`` for a family file's class."""
    module = cls.__module__
    if module.startswith(FILE_MODULE_PREFIX):
        return f"{FILE_CLASS_PREFIX}{cls.__qualname__}"
    return f"{module}.{cls.__qualname__}"


def identity_sizes(family: TaskFamily) -> list[int]:
    """The sizes the layouts' digest draws at: every supported size up to :data:`IDENTITY_MAX_SIZE`, else the least."""
    sizes = sorted(int(s) for s in family.sizes)
    return [s for s in sizes if s <= IDENTITY_MAX_SIZE] or sizes[:1]


def layouts_sha256(family: TaskFamily) -> str:
    """sha256 of the layouts the family's generator draws from seeds ``0 .. IDENTITY_DRAWS - 1`` at each size of
    :func:`identity_sizes` (lines ``size:seed:layout id``): what its generator does, not how its file is written."""
    from gan_transfer.families.layout_bounds import check_drawn

    lines = []
    for size in identity_sizes(family):
        for seed in range(IDENTITY_DRAWS):
            try:  # the generator is the family's code: any failure is a clear error naming it
                layout = family.generate(size, seed)
            except ValueError:
                raise
            except Exception as err:
                raise ValueError(f"task family {family.name!r}: generate(size={size}, seed={seed}) failed: "
                                 f"{type(err).__name__}: {err}") from err
            lines.append(f"{size}:{seed}:{''.join(check_drawn(family, layout, size, seed))}\n")
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def sampler_identity(family: TaskFamily) -> str:
    """Which class's ``conditional_sampler`` draws the family's posterior layouts (the family's version covers what
    it does), or the generic rejection sampler's name when the family has none of its own."""
    from gan_transfer.families.base import TaskFamily

    owner = next(c for c in type(family).__mro__ if "conditional_sampler" in vars(c))
    if owner is TaskFamily:
        return "gan_transfer.families.sampling.RejectionSampler (generic)"
    return f"{class_name(owner)}.conditional_sampler"


def check_version(family: TaskFamily) -> int:
    """The family's declared version, checked: a positive integer."""
    version = family.version
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(f"task family {family.name!r}: version is {version!r}; expected a positive integer, bumped "
                         "when its generator, rules, knowledge rule or sampler change")
    return version


def identity(family: TaskFamily) -> dict[str, Any]:
    """The family's identity (module docs), computed once per family object and parameters."""
    params = family.params()
    key = json.dumps([params, family.version, family.name, list(family.sizes)], sort_keys=True, default=str)
    cached = family.__dict__.get("_identity_cache")
    if cached is not None and cached[0] == key:
        return json.loads(cached[1])
    out = {"family": family.name, "class": class_name(type(family)), "params": params,
           "version": check_version(family), "layouts_sha256": layouts_sha256(family),
           "sampler": sampler_identity(family)}
    family.__dict__["_identity_cache"] = (key, json.dumps(out, sort_keys=True, default=str))
    return json.loads(json.dumps(out, sort_keys=True, default=str))


def legacy_identity(family: TaskFamily) -> dict[str, Any] | None:
    """The identity this family had before versions: its source file's sha256 (as the file is now) and, for a
    family file's class, a module named after that file's digest; ``None`` when its source cannot be found."""
    try:
        source = inspect.getsourcefile(type(family))
    except (TypeError, OSError):  # a class with no source file (defined at a prompt)
        return None
    if not source or not Path(source).is_file():
        return None
    digest = hashlib.sha256(Path(source).read_bytes()).hexdigest()
    cls = type(family)
    module = f"{FILE_MODULE_PREFIX}{digest[:16]}" if cls.__module__.startswith(FILE_MODULE_PREFIX) else cls.__module__
    return json.loads(json.dumps({"family": family.name, "class": f"{module}.{cls.__qualname__}",
                                  "params": family.params(), "source_sha256": digest}, sort_keys=True, default=str))


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def check_identity_map(data: Any, source: str) -> dict[str, Any]:
    """A parsed identity map, checked: its format, identity pairs and rows of hashes.

    :raises ValueError: naming the file and the field.
    """
    if not isinstance(data, dict) or data.get("format") != MAP_FORMAT or data.get("format_version") != \
            MAP_FORMAT_VERSION:
        raise ValueError(f"{source}: not a family identity map ({MAP_FORMAT!r} version {MAP_FORMAT_VERSION})")
    pairs = data.get("identities")
    if not isinstance(pairs, list) or not all(isinstance(p, dict) and isinstance(p.get("old"), dict)
                                              and isinstance(p.get("new"), dict) for p in pairs):
        raise ValueError(f"{source}: 'identities' must be a list of {{'old': identity, 'new': identity}}")
    rows = data.get("rows")
    if not isinstance(rows, dict) or not all(
            isinstance(v, dict) and all(isinstance(h, list) and len(h) == 2 and all(isinstance(x, str) for x in h)
                                        for h in v.values()) for v in rows.values()):
        raise ValueError(f"{source}: 'rows' must map each folder to {{row: [old hash, new hash]}}")
    return data


@lru_cache(maxsize=4)
def _read_map(path: str, mtime: float) -> str:
    from gan_transfer.jsonio import read_json

    return _canon(check_identity_map(read_json(Path(path), "family identity map", max_bytes=16 << 20), path))


def read_identity_map(path: str | Path = MAP_FILE) -> dict[str, Any]:
    """The identity map (:data:`MAP_FILE`), checked; an empty one when the file does not exist."""
    path = Path(path)
    if not path.is_file():
        return {"format": MAP_FORMAT, "format_version": MAP_FORMAT_VERSION, "identities": [], "rows": {}}
    return json.loads(_read_map(str(path), path.stat().st_mtime))


def legacy_identities(family: TaskFamily, identity_map: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """The legacy identities that name this family: those the map pairs with its identity today, and the one its
    source gives now (:func:`legacy_identity`, for a family of the user's made before the change)."""
    current = _canon(family.describe())
    pairs = (identity_map if identity_map is not None else read_identity_map())["identities"]
    out = [p["old"] for p in pairs if _canon(p["new"]) == current]
    own = legacy_identity(family)
    if own is not None and _canon(own) not in {_canon(o) for o in out}:
        out.append(own)
    return out


def is_legacy(stored: Any, family: TaskFamily, identity_map: Mapping[str, Any] | None = None) -> bool:
    """Whether a stored identity is a legacy identity of this family (:func:`legacy_identities`)."""
    return isinstance(stored, dict) and _canon(stored) in {_canon(o) for o in legacy_identities(family, identity_map)}


def same_family(stored: Any, family: TaskFamily, identity_map: Mapping[str, Any] | None = None) -> bool:
    """Whether a stored identity names this family: its identity today, or one of its legacy identities."""
    return isinstance(stored, dict) and (_canon(stored) == _canon(family.describe())
                                         or is_legacy(stored, family, identity_map))


def check_identity(stored: Any, family: TaskFamily, what: str) -> None:
    """Refuse what was made for another identity of the family.

    :param stored: the identity it records (a ``describe()`` object).
    :param family: the family it is used with.
    :param what: what it is, for the error (``"the layout prior X"``).
    :raises ValueError: naming both identities.
    """
    if not same_family(stored, family):
        raise ValueError(f"{what} was made for task family identity {_canon(stored)}; task family {family.name!r} "
                         f"is now {_canon(family.describe())} (another family, other parameters, another version or "
                         "other layouts: rebuild it; one made before family versions is migrated by "
                         f"{MIGRATE_COMMAND})")
