"""The thesis's prior rows in the families benchmark, on a task family on FrozenLake's grid with a prior trained there.

The FrozenLake benchmark's learning rows that use a prior slot (:data:`gan_transfer.benchmark.specs.METHOD_SPECS`:
the Policy GAN's ``l2_*`` / ``disc_*`` rows, the mixture's ``mix_*``, the conditional prior's ``cond_*``) run in the
families preset under their own names when named (``--methods disc_pair,cond_pull``): never by default, so the
preset's rows and published hashes are unchanged. The row is the FrozenLake row's spec, its components built by
the same :func:`gan_transfer.benchmark.methods.components`, on the family's layouts in the lockstep engine. The
search rows (``search_*``, ``hybrid*``: they search on FrozenLake's dense model) and the ``q="sized"`` rows (tuned
on FrozenLake's maps) are not among them.

Each row's prior fills its slot from the command line (``--prior``, ``--conditional-prior``, ``--mixture-prior``,
``--any-size-prior``: :data:`SLOT_FLAGS`) and is checked before any work: the family is on FrozenLake's grid
(:func:`~gan_transfer.families.lake_grid.check_lake_grid`), the prior was trained on *this* family's dataset (its
metadata's family identity, :meth:`~gan_transfer.prior.base.TablePrior.check_trained_family`: FrozenLake's shipped
priors are refused on ClusteredLake), it serves the size, and it never trained on a held-out layout
(:func:`check_held_out`). The row's configuration hash covers the prior's content id
(:func:`gan_transfer.benchmark.priors.prior_id`), so a retrained prior never reuses old results.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

from gan_transfer.benchmark.priors import SLOT_FLAGS, SLOT_KINDS
from gan_transfer.benchmark.specs import METHOD_SPECS, SIZED, MethodSpec
from gan_transfer.families.base import TaskFamily

#: the slot of each prior and the default of its flag where the FrozenLake benchmark has one (a FrozenLake prior,
#: refused on another family: the error names the flag to give)
SLOT_DEFAULTS: Mapping[str, str | None] = MappingProxyType(
    {"gan": "default", "conditional": "conditional_4x4", "any_size": "conditional", "mixture": None})


def _eligible(spec: MethodSpec) -> bool:
    return spec.kind == "learn" and spec.prior in SLOT_KINDS and spec.source is None and spec.q != SIZED


#: the thesis's rows the families preset can run, by name
THESIS_ROWS: Mapping[str, MethodSpec] = MappingProxyType(
    {name: spec for name, spec in METHOD_SPECS.items() if _eligible(spec)})


def is_thesis_row(name: str) -> bool:
    """Whether ``name`` is a thesis row the families preset runs with a prior (:data:`THESIS_ROWS`)."""
    return name in THESIS_ROWS


def family_row(name: str) -> Any:
    """The :class:`~gan_transfer.benchmark.families.FamilyRow` of a thesis row (its prior not yet filled)."""
    from gan_transfer.benchmark.families import FamilyRow

    spec = THESIS_ROWS[name]
    return FamilyRow(name, f"{spec.label} (the {spec.prior} prior trained on the family's dataset)", spec=spec,
                     needs=f"a {SLOT_KINDS[spec.prior]} prior trained on the family's dataset "
                           f"({SLOT_FLAGS[spec.prior]})")


def slot_value(spec: MethodSpec, priors: Mapping[str, Any] | None) -> Any:
    """What fills the row's slot: the value given for it, else the FrozenLake benchmark's default (refused later
    on a family other than FrozenLake, naming the flag)."""
    given = (priors or {}).get(spec.prior)
    value = SLOT_DEFAULTS[spec.prior] if given is None else given
    if value is None:
        raise ValueError(f"row {spec.name!r} needs {SLOT_FLAGS[spec.prior]}: a {SLOT_KINDS[spec.prior]} prior trained "
                         "on the family's dataset")
    return value


def load_row_prior(family: TaskFamily, size: int, spec: MethodSpec, value: Any) -> Any:
    """The row's prior, loaded and checked against the family and size (before any work).

    :raises ValueError: naming the row: the family off FrozenLake's grid, a prior of another kind, trained on
        another family, or for another size.
    """
    from gan_transfer.benchmark.priors import load_slot
    from gan_transfer.families.lake_grid import check_lake_grid

    where = f"row {spec.name!r}"
    check_lake_grid(family, size, where)
    try:
        prior = load_slot(value, spec.prior, SLOT_KINDS[spec.prior], family=family)
        from gan_transfer.prior.grid_conditional import fit_size

        prior = fit_size(prior, size * size)  # an any-size prior at this side (others as they are)
        prior.check_fits(size * size)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    return prior


def check_held_out(prior: Any, name: str, ids: Sequence[str]) -> None:
    """Refuse a row's prior that trained on one of the held-out layouts (their content, not their seeds)."""
    from gan_transfer.prior import check_disjoint

    try:
        check_disjoint(prior, list(ids))
    except ValueError as err:
        raise ValueError(f"row {name!r}: {err} (a family's training layouts leave out its first test layouts: "
                         "gan_transfer.families.lake_grid.HELD_OUT)") from None


def resolved_row(row: Any, family: TaskFamily, size: int, priors: Mapping[str, Any] | None) -> Any:
    """The row with its prior filled: the value's path (or name) and the prior's content id (hashed)."""
    from dataclasses import replace

    from gan_transfer.benchmark.priors import prior_id

    value = slot_value(row.spec, priors)
    prior = load_row_prior(family, size, row.spec, value)
    return replace(row, prior=value if isinstance(value, str) else str(value), prior_sha256=prior_id(prior))


def components(row: Any, family: TaskFamily, size: int) -> list[Any]:
    """The row's engine components: the FrozenLake row's own (:func:`gan_transfer.benchmark.methods.components`),
    its prior reloaded and checked to be the one resolved."""
    from gan_transfer.benchmark.methods import components as row_components
    from gan_transfer.benchmark.priors import prior_id

    prior = load_row_prior(family, size, row.spec, row.prior)
    if prior_id(prior) != row.prior_sha256:
        raise ValueError(f"row {row.name!r}: the prior {row.prior} changed since the row was resolved (content id "
                         f"{prior_id(prior)}, expected {row.prior_sha256})")
    return row_components(row.spec, prior)
