"""The ``families`` benchmark: prior-free rows, the model-based yardstick and posterior planning on task families.

One resumable folder per family and size, ``<out>/<family>_<size>/``: ``runs/<row>__seed<k>.npz`` (written
atomically as soon as its job, the row on every layout for that seed, finishes; a rerun reuses the files of the
same configuration and refuses those of another one) and ``config.json``. The jobs run in one process, on a process
pool or on Ray (:mod:`gan_transfer.benchmark.executor`), with the same files from each. A row's configuration hash
covers its settings, the budget and the evaluation grid, the layouts, and the family's
:meth:`~gan_transfer.families.base.TaskFamily.describe` (its identity: name, class, parameters, version, a digest of
the layouts it draws and its sampler; never its file's bytes). A folder written under a family's legacy identity (its
source file's sha256, before versions) is migrated in place when a run resumes it
(:func:`gan_transfer.benchmark.family_migrate.migrate_family_folder`).

The rows (:data:`FAMILY_ROWS`):

- ``vanilla``, ``optimistic``, ``ucb``: Q-learning epsilon-greedy, from optimistic initial values, and UCB
  Q-learning, with the package's tuned-vanilla settings (:data:`gan_transfer.presets.TUNED_Q`), ``q_init_value``
  1 (the largest return of every family) and UCB's default bonus. They are *not* tuned per family: no tuned
  record of a task family exists yet, and the report says so;
- ``model_based``: the yardstick, planning with the family's rules on what the run knows, unknown cells free
  (:class:`~gan_transfer.engine.components.ModelBasedPlanner`), the first of its tied actions taken (on MiniGrid:
  turning before moving forward);
- ``model_based_forward``: the same yardstick with its ties going forward first
  (:mod:`gan_transfer.engine.tie_order`), the order of the three (today's, forward first, random) that planned best
  on each MiniGrid family's validation layouts (``benchmarks/search_yardstick_ties.py``); the report's ratios are
  taken over it where a family ran it (:data:`YARDSTICKS`), ``model_based``'s kept beside them. Not on the example
  family, whose actions have no forward;
- ``psrl``: posterior sampling with the family's conditional sampler
  (:class:`~gan_transfer.engine.family_posterior.FamilyPosteriorSampling`);
- ``posterior_planner``: the yardstick's planner on the conditional marginals of :data:`MEAN_PLANNER_DRAWS` (32)
  posterior draws, a Monte Carlo row (:class:`~gan_transfer.engine.family_posterior.PosteriorMeanPlanner`); its
  name is kept, as its configuration hash and published files are;
- ``exact_posterior_planner``: the same planner on the *exact* conditional marginals, the reference of the
  posterior rows (:class:`~gan_transfer.engine.family_posterior.ExactPosteriorPlanner`); only on a family whose
  sampler computes its marginals exactly (the MiniGrid enumerations, not the example's particle filter);
- ``prior``: the family's learnt layout prior planned on, the same planner on the prior's belief
  (:class:`~gan_transfer.engine.belief_planner.BeliefPlanner`): the shipped prior of a MiniGrid family
  (:func:`~gan_transfer.prior.family_shipped.resolve_family_prior`), or for a family written in a file the
  checkpoint ``family_<name>`` beside that file (the example's ``examples/family_ClusteredLake``). Its
  configuration hash covers the checkpoint's ``tensors_sha256``, so a retrained prior never reuses old results.

Named with ``rows`` (``--methods``), never by default, the thesis's prior rows run too on a family on FrozenLake's
grid, with a prior trained on the family's dataset (:mod:`gan_transfer.benchmark.family_thesis_rows`: ``disc_pair``,
``cond_pull``, ...; their priors given as ``priors``, ``--prior`` / ``--conditional-prior`` / ...).

Every run is evaluated exactly (:func:`gan_transfer.families.exact.evaluate_greedy`) on the grid of
:func:`evaluation_grid`: every 10 steps for the first 2,000, then log-spaced to the budget. The figure of merit is
the regret of the greedy policy's exact success within the family's step limit (the area between the optimum's
success and the curve, per step), MiniGrid's return beside it (:mod:`gan_transfer.benchmark.families_report`).
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.executor import Job, JobRunner, job_runner
from gan_transfer.benchmark.family_results import (  # noqa: F401 - the run files' API, also reached from here
    MAX_RESULT_BYTES,
    RowExpect,
    check_family_config,
    read_row_result,
    result_path,
    reusable_row_result,
    row_expect,
    write_row_result,
)
from gan_transfer.benchmark.methods import engine_settings
from gan_transfer.benchmark.specs import MethodSpec, spec_settings
from gan_transfer.engine import Component, KnowledgeTracking, ModelBasedPlanner, run_lockstep
from gan_transfer.engine.belief_planner import BeliefPlanner
from gan_transfer.engine.family_posterior import (
    ExactPosteriorPlanner,
    FamilyPosteriorSampling,
    PosteriorMeanPlanner,
    check_family_posterior,
)
from gan_transfer.engine.state import RunState
from gan_transfer.engine.tie_order import DEFAULT_TIE_ORDER, check_tie_order, forward_action
from gan_transfer.families import exact
from gan_transfer.families.base import TaskFamily, layout_id
from gan_transfer.outputs import check_output_dir, write_text_atomic

#: the file format of a families result (bumped when its arrays change)
FAMILY_RESULT_FORMAT = 1
#: the example family, read from the repository's ``examples/`` (:func:`example_family_file`; never the current
#: directory's)
EXAMPLE_FAMILY = "examples/clustered_lake.py:ClusteredLake"
#: the repository holding this package (its ``examples/``)
REPO = Path(__file__).resolve().parents[2]
#: posterior draws behind each plan of the Monte Carlo posterior planner (``posterior_planner``)
MEAN_PLANNER_DRAWS = 32
#: the row of the family's learnt layout prior
PRIOR_ROW = "prior"
#: the posterior planner on the exact marginals, the posterior rows' reference
EXACT_ROW = "exact_posterior_planner"
#: the yardstick whose ties go forward first (the order chosen on the MiniGrid families' validation layouts)
FORWARD_YARDSTICK = "model_based_forward"


@dataclass(frozen=True)
class FamilyRow:
    """One row of the families benchmark.

    :param name: file-safe key.
    :param label: for tables and plots.
    :param planner: ``None`` (a learning row: ``spec``'s Q-learning) or ``"discovered"`` (the yardstick),
        ``"psrl"``, ``"posterior_mean"`` (on draws), ``"exact_marginals"`` or ``"prior"``.
    :param spec: a learning row's settings (:class:`~gan_transfer.benchmark.specs.MethodSpec`).
    :param needs: what the row needs of a family, for the error before any work.
    :param prior: the ``prior`` row's checkpoint (its stem), set per family by :func:`resolved_rows`.
    :param prior_sha256: that checkpoint's ``tensors_sha256`` (its configuration hash covers it).
    :param ties: a planner row's order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`). The
        configuration hash covers it only when it is not ``"first"``, the order every row had before the setting
        existed: so every published row keeps its hash and files, and a row of another order never reuses them.
    """

    name: str
    label: str
    planner: str | None = None
    spec: MethodSpec | None = None
    needs: str = "exact_model"
    prior: str | None = None
    prior_sha256: str | None = None
    ties: str = DEFAULT_TIE_ORDER

    def __post_init__(self) -> None:
        check_tie_order(self.ties, f"row {self.name!r}'s ties")
        if self.spec is not None and self.ties != DEFAULT_TIE_ORDER:
            raise ValueError(f"row {self.name!r} learns (Q-learning): its ties are np.argmax's, not a planner's order")

    def settings(self) -> dict[str, Any]:
        """The row's settings as plain data (its configuration hash covers them)."""
        if self.spec is not None:
            if self.spec.prior is None:
                return {"learn": spec_settings(self.spec, presentation=False)}
            if self.prior_sha256 is None:  # a thesis row: its prior's content id is part of its hash
                raise ValueError(f"row {self.name!r} has no prior yet: it is filled by resolved_rows(..., priors)")
            return {"learn": spec_settings(self.spec, presentation=False), "prior_id": self.prior_sha256}
        out: dict[str, Any] = {"planner": self.planner, **dict(presets.MODEL_BASED)}
        if self.ties != DEFAULT_TIE_ORDER:  # today's order stays out: the published hashes are unchanged
            out["ties"] = self.ties
        if self.planner == "posterior_mean":
            out["n_draws"] = MEAN_PLANNER_DRAWS
        if self.planner == "prior":
            if self.prior_sha256 is None:
                raise ValueError(f"row {self.name!r} has no layout prior yet: its prior is the family's, found by "
                                 "resolved_rows(family, ...)")
            out["prior_tensors_sha256"] = self.prior_sha256
        return out


def _rows() -> dict[str, FamilyRow]:
    tuned = {"q": "tuned", "group": "prior_free"}
    eps = presets.MODEL_BASED["exploration_initial_eps"]
    return {r.name: r for r in (
        FamilyRow("vanilla", "Q-learning, epsilon-greedy (tuned-vanilla settings, not tuned per family)",
                  spec=MethodSpec("vanilla_family", "vanilla", **tuned)),
        FamilyRow("optimistic", "Q-learning from optimistic initial values 1", spec=MethodSpec(
            "optimistic_family", "optimistic", q_overrides=(("q_init_value", 1.0),), **tuned)),
        FamilyRow("ucb", f"UCB Q-learning (bonus {presets.UCB_EXPLORATION['ucb_bonus']}, v_max 1)", spec=MethodSpec(
            "ucb_family", "ucb", exploration="ucb", q_overrides=(("q_init_value", 1.0),), **tuned)),
        FamilyRow("model_based", f"MODEL-BASED yardstick: the family's rules, unknown cells free, epsilon {eps}",
                  planner="discovered", needs="exact_model, knowledge, assumed_layout"),
        FamilyRow(FORWARD_YARDSTICK, "MODEL-BASED yardstick, ties forward first: the family's rules, unknown cells "
                  f"free, epsilon {eps}", planner="discovered",
                  needs="exact_model, knowledge, assumed_layout, a forward action", ties="forward"),
        FamilyRow("psrl", f"PSRL: plans on a layout from the family's conditional sampler, epsilon {eps}",
                  planner="psrl", needs="a conditional sampler (tile_knowledge)"),
        # the label only (no hash covers it) says this row is Monte Carlo; its name stays, as its hash does
        FamilyRow("posterior_planner", f"posterior planner, {MEAN_PLANNER_DRAWS} draws: the yardstick's planner on "
                  f"the mean model of {MEAN_PLANNER_DRAWS} posterior draws (Monte Carlo marginals), epsilon {eps}",
                  planner="posterior_mean", needs="a conditional sampler (tile_knowledge)"),
        FamilyRow(PRIOR_ROW, "layout prior: the yardstick's planner on the family's learnt layout prior's belief, "
                  f"epsilon {eps}", planner="prior", needs="a layout prior (shipped, or family_<name> beside the "
                  "family's file)"),
        FamilyRow(EXACT_ROW, "exact posterior planner: the yardstick's planner on the exact conditional marginals "
                  f"(no draws), epsilon {eps}", planner="exact_marginals",
                  needs="a conditional sampler with exact marginals (marginals_exact)"),
    )}


FAMILY_ROWS: Mapping[str, FamilyRow] = MappingProxyType(_rows())
#: the yardstick every ratio of the report is taken over: the first of these a family ran (the MiniGrid families'
#: ``model_based_forward``, the order chosen on their validation layouts, benchmarks/search_yardstick_ties.py; the
#: example family, which has no forward action, keeps ``model_based``)
YARDSTICKS = (FORWARD_YARDSTICK, "model_based")
#: the yardstick of the first tie order (turning before moving forward), whose ratios the report keeps beside
FIRST_TIES_YARDSTICK = "model_based"


@dataclass(frozen=True)
class FamilyEntry:
    """One family at one size in a preset.

    :param family: a registered name or ``FILE.py:NAME``.
    :param size: the layouts' side.
    :param timesteps: the budget of every run.
    :param skip: rows the preset leaves out of this entry by default (run when named with ``rows``), each with why.
    """

    family: str
    size: int
    timesteps: int
    skip: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class FamiliesPreset:
    """The families benchmark's size.

    :param name: the preset's name.
    :param entries: the families and sizes, each with its budget.
    :param n_layouts: held-out test layouts per family (all of them for an unsplit family).
    :param seeds: seeds per layout.
    :param rows: the rows run (:data:`FAMILY_ROWS`).
    :param n_boot: bootstrap replicates of every interval.
    """

    name: str
    entries: tuple[FamilyEntry, ...]
    n_layouts: int = 20
    seeds: int = 5
    rows: tuple[str, ...] = tuple(FAMILY_ROWS)
    n_boot: int = 2000


_MINIGRID = ("LavaCrossingS9N2", "LavaCrossingS9N3", "LavaCrossingS11N5", "SimpleCrossingS9N2",
             "SimpleCrossingS9N3", "SimpleCrossingS11N5")
#: why the preset leaves the 32-draw posterior planner out of the example family at 8x8
EXAMPLE_8X8_SAMPLER = ("not run yet: its sampler no longer fails on it (a chain takes over where the particle filter, "
                       "which stopped the first run after 50 minutes, finds no agreeing particle), but the row costs "
                       "about 36 CPU seconds per layout and seed, an hour for the entry, past the preset's time")
#: why the preset leaves the exact posterior planner out of the example family (both sizes)
EXAMPLE_NOT_EXACT = "the example's sampler, a particle filter, only estimates the marginals: it has no exact ones"
#: why the preset leaves the forward-first yardstick out of the example family (both sizes)
EXAMPLE_NO_FORWARD = "the example's actions (left, down, right, up) all move: none is forward"
#: the rungs the budget rule picks from
BUDGET_LADDER = (100_000, 300_000, 1_000_000)
#: how each entry's budget was chosen (the preset's entries below follow it)
BUDGET_RULE = ("the smallest rung of 100k, 300k, 1M timesteps at which the best prior-free model-free row (Q-learning, "
               "optimistic, UCB with the tuned-vanilla settings, probed on 10 validation layouts before the tuning) "
               "ends at 0.9 of the optimum or more, capped at 300k, the most the whole preset affords within 60 "
               "minutes on 2 cores. LavaCrossing is at the cap: none of the probe's rows reached 0.9 of the optimum "
               "by 300k (the tuned-vanilla Q-learning is at 0.6 of it at 1M on LavaCrossingS9N2); tuned at 300k on "
               "validation layouts, the optimistic row does")
#: the budgets of :data:`BUDGET_RULE` (benchmarks/results/families/README.md gives the probe)
FAMILIES_PRESET = FamiliesPreset("families", entries=(
    *(FamilyEntry(name, 11 if "S11" in name else 9, 100_000 if name.startswith("SimpleCrossingS9") else 300_000)
      for name in _MINIGRID),
    FamilyEntry(EXAMPLE_FAMILY, 6, 100_000, skip=((EXACT_ROW, EXAMPLE_NOT_EXACT),
                                                  (FORWARD_YARDSTICK, EXAMPLE_NO_FORWARD))),
    FamilyEntry(EXAMPLE_FAMILY, 8, 300_000, skip=(("posterior_planner", EXAMPLE_8X8_SAMPLER),
                                                  (EXACT_ROW, EXAMPLE_NOT_EXACT),
                                                  (FORWARD_YARDSTICK, EXAMPLE_NO_FORWARD)))))
#: the families tuned-baselines record that ships in the package: ``tune-baselines --family`` of every entry of
#: :data:`FAMILIES_PRESET` at its budget (benchmarks/results/tune_baselines/families/ holds the candidates' runs)
SHIPPED_FAMILY_RECORD = Path(__file__).resolve().with_name("tuned_family_baselines.json")


def evaluation_grid(timesteps: int, fine_until: int = 2000, fine_every: int = 10, n_log: int = 40) -> np.ndarray:
    """The evaluation points: every ``fine_every`` steps up to ``fine_until``, then ``n_log`` log-spaced to the budget.

    :param timesteps: the budget (the last point).
    :return: sorted distinct int64 points, 0 first.
    """
    if isinstance(timesteps, bool) or not isinstance(timesteps, (int, np.integer)) or timesteps < fine_every:
        raise ValueError(f"timesteps is {timesteps!r}; expected an integer of at least {fine_every}")
    fine = np.arange(0, min(fine_until, timesteps) + 1, fine_every)
    coarse = np.geomspace(fine_until, timesteps, n_log).round() if timesteps > fine_until else np.zeros(0)
    return np.unique(np.concatenate([fine, coarse, [timesteps]]).astype(np.int64))


class GridEvaluation(Component):
    """Exact evaluation of every run's greedy policy at the points of a grid (put it last).

    :param grid: the timesteps at which to evaluate (0 included: after the components' start).
    """

    def __init__(self, grid: np.ndarray) -> None:
        self.grid = np.asarray(grid, dtype=np.int64)

    def start(self, run: RunState) -> None:
        self.success = np.zeros((run.n_runs, len(self.grid)))
        self.returns = np.zeros((run.n_runs, len(self.grid)))
        self._at = {int(t): k for k, t in enumerate(self.grid)}
        if 0 in self._at:
            self._record(run, self._at[0])

    def _record(self, run: RunState, k: int) -> None:
        values = exact.evaluate_greedy(run.model, run.q)
        self.success[:, k], self.returns[:, k] = values.success, values.returns

    def step(self, run: RunState) -> None:
        k = self._at.get(run.t + 1)
        if k is not None:
            self._record(run, k)


def example_family_file() -> Path:
    """The example family's file in the repository (``<repo>/examples/clustered_lake.py``), found from this module,
    never from the current directory (a folder holding another ``examples/clustered_lake.py`` runs nothing).

    :raises ValueError: the package runs outside its repository (the example ships with the repository only).
    """
    path = REPO / EXAMPLE_FAMILY.rpartition(":")[0]
    if not path.is_file():
        raise ValueError(f"the example family {EXAMPLE_FAMILY.rpartition(':')[2]!r} ships in the repository's "
                         f"examples/, not with the installed package: {path} does not exist (name its file with "
                         "--family FILE.py:ClusteredLake)")
    return path


def resolve_family(text: str | TaskFamily, allow_file: bool = True) -> TaskFamily:
    """A preset entry's family: a registered name, ``FILE.py:NAME``, or the example (from the repository).

    :param text: a family, a name, or ``FILE.py:NAME``.
    :param allow_file: whether a ``FILE.py:NAME`` may run (``False`` for a name read from a file: registered names
        only, :func:`gan_transfer.families.loader.resolve_registered`).
    """
    from gan_transfer.families.loader import resolve_family as resolve

    if isinstance(text, TaskFamily):
        return text
    if text == EXAMPLE_FAMILY and allow_file:  # the package's own example: the repository's file, wherever we run
        return resolve(f"{example_family_file()}:{EXAMPLE_FAMILY.rpartition(':')[2]}")
    return resolve(text, allow_file=allow_file)


def check_entry_size(family: TaskFamily, size: int, n_layouts: int, workers: int = 1) -> None:
    """An entry's held-out layouts counted against the family's (:func:`~gan_transfer.families.layout_bounds.
    max_layouts`) and its runs bounded by their memory (:func:`~gan_transfer.families.limits.check_benchmark_runs`:
    one row x seed job per process, ``workers`` processes at once), before any layout is drawn."""
    from gan_transfer.families.layout_bounds import check_wanted
    from gan_transfer.families.limits import check_benchmark_runs

    if family.is_split(size):
        check_wanted(family, size, "test", n_layouts)
        check_benchmark_runs(family, size, n_layouts, workers)
    else:  # an unsplit family runs all of its layouts, whatever --n-maps says
        check_benchmark_runs(family, size, family.n_layouts(size), workers, "all layouts of an unsplit family")


def check_rows(family: TaskFamily, size: int, rows: Sequence[str], priors: Mapping[str, Any] | None = None) -> None:
    """Every row known, and the family has what each needs; a ValueError naming the row and the piece, before work.

    :param priors: the thesis rows' priors by slot (:mod:`gan_transfer.benchmark.family_thesis_rows`).
    """
    from gan_transfer.benchmark import family_thesis_rows as thesis
    from gan_transfer.families.loader import check_family_name

    check_family_name(family.name)  # it names the family's folder
    unknown = [r for r in rows if r not in FAMILY_ROWS and not thesis.is_thesis_row(r)]
    if unknown:
        raise ValueError(f"unknown families rows {unknown}; expected among {list(FAMILY_ROWS)}, or a thesis row with a "
                         f"prior trained on the family's dataset: {', '.join(thesis.THESIS_ROWS)}")
    family.check_size(size)
    for name in rows:
        if thesis.is_thesis_row(name):
            spec = thesis.THESIS_ROWS[name]
            thesis.load_row_prior(family, size, spec, thesis.slot_value(spec, priors))
            continue
        row = FAMILY_ROWS[name]
        if row.ties == "forward":
            try:
                forward_action(family)
            except ValueError as err:
                raise ValueError(f"row {name!r}: {err}") from None
        if row.planner == "discovered" and not family.free_tile:
            raise ValueError(f"row {name!r} needs task family {family.name!r} to name its free_tile (the tile an "
                             "unknown cell is assumed to be)")
        if row.planner in ("psrl", "posterior_mean", "exact_marginals"):
            check_family_posterior(family, size, name)
        if row.planner == "exact_marginals":
            check_exact_marginals(family, size, name)
        if row.planner == "prior":
            family_layout_prior(family, size, name)


def check_exact_marginals(family: TaskFamily, size: int, row: str = EXACT_ROW) -> None:
    """Check, before any work, that a family's conditional sampler computes its marginals exactly.

    :raises ValueError: naming the row and the sampler (an estimate, such as the example's particle filter, is no
        exact marginal).
    """
    from gan_transfer.families.sampling import conditional_sampler

    sampler = conditional_sampler(family, size)
    if not sampler.exact_marginals:
        raise ValueError(f"row {row!r} needs exact conditional marginals of task family {family.name!r}: its "
                         f"{sampler.source} {'only estimates them' if sampler.has_marginals else 'gives none'} "
                         "(row 'posterior_planner' plans on draws instead)")


def family_layout_prior(family: TaskFamily, size: int, row: str = PRIOR_ROW) -> tuple[Path, Any]:
    """The ``prior`` row's layout prior of a family: its shipped one, else ``family_<name>`` beside the family's file.

    :param family: the family.
    :param size: the layouts' side (the prior must serve it).
    :param row: the row's name, for the error.
    :return: ``(checkpoint stem, loaded FamilyPrior)`` (its tensors checked against their ``tensors_sha256``).
    :raises ValueError: naming the row and what is missing (no prior, or one that does not serve the family or size).
    """
    from gan_transfer.prior.family_shipped import resolve_family_prior, shipped_family_priors
    from gan_transfer.prior.paths import METADATA_SUFFIX

    shipped = shipped_family_priors()
    if family.name in shipped:
        stem, which = shipped[family.name], "conditional"
    else:
        source = inspect.getsourcefile(type(family))
        stem = Path(source).resolve().parent / f"family_{family.name}" if source else Path(f"family_{family.name}")
        which = str(stem)
        if not Path(f"{stem}{METADATA_SUFFIX}").is_file():
            raise ValueError(f"row {row!r} needs a layout prior of task family {family.name!r}: none is shipped "
                             f"(shipped: {sorted(shipped)}) and there is no {stem.name}{METADATA_SUFFIX} beside the "
                             f"family's file (train one with gan-transfer train-family-prior --family ...)")
    try:
        prior = resolve_family_prior(which, family)
        prior.check_family(family, size)
    except ValueError as err:
        raise ValueError(f"row {row!r}: {err}") from None
    return Path(stem), prior


def held_out_layouts(family: TaskFamily, size: int, n: int) -> list[tuple[str, ...]]:
    """The held-out layouts: the family's test set (``n`` of them), or all of an unsplit family's."""
    if not family.is_split(size):
        return list(family.layout_set(size, "all", 0))
    return list(family.layout_set(size, "test", n))


def config_hash(family: TaskFamily, row: FamilyRow, timesteps: int, grid: np.ndarray, ids: Sequence[str]) -> str:
    """A row's configuration hash: its settings, the budget, the grid, the layouts and the family's describe()."""
    return row_hash(family.describe(), row.settings(), timesteps, grid, ids)


def row_hash(identity: Mapping[str, Any], settings: Mapping[str, Any], timesteps: int, grid: Sequence[int],
             ids: Sequence[str]) -> str:
    """:func:`config_hash` of a family identity and a row's settings as plain data (what ``config.json`` records):
    the migration recomputes a row's hash under its legacy identity and its identity today with it."""
    blob = json.dumps({"family": identity, "row": settings, "timesteps": int(timesteps),
                       "grid": [int(t) for t in grid], "layouts": list(ids), "format": FAMILY_RESULT_FORMAT},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def row_components(row: FamilyRow, family: TaskFamily, size: int | None = None) -> list[Component]:
    """The engine components of a planner row (none for a learning row): what :func:`run_row` runs, also driven by
    :mod:`gan_transfer.benchmark.bayes_optimal_rows`. ``size`` is needed only by the thesis's rows."""
    if row.spec is not None and row.spec.prior is not None:  # a thesis row: the FrozenLake row's own components
        from gan_transfer.benchmark import family_thesis_rows

        if size is None:
            raise ValueError(f"row {row.name!r} is a thesis row: its components need the layouts' size")
        return family_thesis_rows.components(row, family, size)
    gamma, ties = presets.MODEL_BASED["gamma"], row.ties
    if row.planner == "discovered":
        return [KnowledgeTracking(), ModelBasedPlanner(gamma=gamma, ties=ties)]
    if row.planner == "psrl":
        return [KnowledgeTracking(), FamilyPosteriorSampling(gamma=gamma, ties=ties)]
    if row.planner == "posterior_mean":
        return [KnowledgeTracking(), PosteriorMeanPlanner(gamma=gamma, n_draws=MEAN_PLANNER_DRAWS, ties=ties)]
    if row.planner == "exact_marginals":
        return [KnowledgeTracking(), ExactPosteriorPlanner(gamma=gamma, ties=ties)]
    if row.planner == "prior":
        from gan_transfer.prior.family_prior import load_family_prior

        if row.prior is None:
            raise ValueError(f"row {row.name!r} has no layout prior yet: resolve it with resolved_rows(family, ...)")
        prior = load_family_prior(row.prior, family)
        if prior.metadata.get("tensors_sha256") != row.prior_sha256:
            raise ValueError(f"row {row.name!r}: the layout prior {row.prior} changed since the row was resolved "
                             f"(tensors_sha256 {prior.metadata.get('tensors_sha256')}, expected {row.prior_sha256})")
        return [KnowledgeTracking(), BeliefPlanner(prior.belief, prior.classes, gamma=gamma, ties=ties)]
    return []


def run_row(family: TaskFamily, row: FamilyRow, layouts: Sequence[Sequence[str]], seeds: Sequence[int],
            grid: np.ndarray, progress: bool = False) -> dict[int, dict[str, np.ndarray]]:
    """One row on every layout for every seed (one lockstep batch).

    :return: ``{seed: {"success": [M, T], "returns": [M, T], "episodes": [M], "seconds": []}}``.
    """
    t0 = time.perf_counter()
    timesteps = int(grid[-1])
    n, seeds = len(layouts), [int(s) for s in seeds]
    evaluation = GridEvaluation(grid)
    if row.spec is not None:
        settings = engine_settings(row.spec)
        q_init = settings.pop("q_init", None)
    else:
        eps = float(presets.MODEL_BASED["exploration_initial_eps"])
        settings = {"gamma": presets.MODEL_BASED["gamma"], "epsilon": eps, "td": False}
        q_init = None
    res = run_lockstep(list(layouts), np.tile(np.arange(n), len(seeds)), np.repeat(seeds, n), timesteps, timesteps,
                       q_init=q_init, components=[*row_components(row, family, len(layouts[0])), evaluation],
                       family=family,
                       progress=progress, progress_desc=row.name, **settings)
    seconds = (time.perf_counter() - t0) / len(seeds)
    return {s: {"success": evaluation.success[i * n:(i + 1) * n], "returns": evaluation.returns[i * n:(i + 1) * n],
                "episodes": res.episodes[i * n:(i + 1) * n], "seconds": np.array(seconds)}
            for i, s in enumerate(seeds)}


def _row_job(family: TaskFamily, row: FamilyRow, layouts: Sequence[Sequence[str]], seed: int,
             grid: np.ndarray, describe: str, progress: bool = False) -> dict[str, np.ndarray]:
    """One job of the families benchmark: one row on every layout for one seed (in whichever process runs it)."""
    got = json.dumps(family.describe(), sort_keys=True, default=str)
    if got != describe:  # the worker's family is not the one hashed (its file changed during the run)
        raise ValueError(f"task family {family.name!r} in this worker is not the one the run started with "
                         f"(describe() {got} != {describe}); did its file change?")
    return run_row(family, row, layouts, [seed], grid, progress)[int(seed)]


def row_jobs(family: TaskFamily, specs: Mapping[str, FamilyRow], todo: Mapping[str, Sequence[int]],
             layouts: Sequence[Sequence[str]], grid: np.ndarray, where: str, progress: bool = False) -> list[Job]:
    """One job per missing (row, seed), in the rows' order; the family sent once
    (:class:`~gan_transfer.benchmark.executor.Payload`; a family written in a file is run again by each worker).

    :param todo: ``{row: missing seeds}``.
    :param where: the family, size and folder, for messages.
    :param progress: each job's progress bar (for jobs run in this process).
    """
    from gan_transfer.benchmark.executor import Payload

    sent = Payload(family)
    describe = json.dumps(family.describe(), sort_keys=True, default=str)
    layouts = [tuple(x) for x in layouts]
    return [Job(name, int(s), where, _row_job, (sent, specs[name], layouts, int(s), grid, describe, progress))
            for name, missing in todo.items() for s in missing]


@dataclass
class FamilyRun:
    """What :func:`run_family` returns.

    :param folder: the family's results folder.
    :param family: the family.
    :param size: the layouts' side.
    :param layout_ids: the held-out layouts.
    :param grid: the evaluation grid.
    :param computed: (row, seed) pairs computed by this call.
    :param reused: (row, seed) pairs loaded from finished files.
    :param seconds: wall-clock seconds of this call.
    :param hashes: each row's configuration hash.
    :param labels: each row's label.
    :param expect: what its run files must hold (layouts, grid, bounds), for the report's reading.
    """

    folder: Path
    family: TaskFamily
    size: int
    layout_ids: list[str]
    grid: np.ndarray
    computed: list[tuple[str, int]] = field(default_factory=list)
    reused: list[tuple[str, int]] = field(default_factory=list)
    seconds: float = 0.0
    hashes: dict[str, str] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)
    expect: RowExpect | None = None


def family_folder(out: str | os.PathLike, family: TaskFamily, size: int) -> Path:
    """``<out>/<family>_<size>`` (a family's name that could leave ``out``, ``../x``, is a ValueError)."""
    from gan_transfer.families.loader import check_family_name

    return Path(out) / f"{check_family_name(family.name)}_{int(size)}"


def effective_record(family: TaskFamily, size: int, timesteps: int,
                     tuned_record: str | os.PathLike | None) -> str | os.PathLike | None:
    """The tuned-baselines record the learning rows read: the one given, else the shipped one where it holds a search
    of (family, size, budget), else ``None`` (the tuned-vanilla settings, which the rows' labels say).

    :raises ValueError: the shipped record holds a search of the family's name, size and budget made for another
        identity of the family (another version, other parameters or layouts), naming both identities: the rows
        never fall back to untuned settings silently.
    """
    from gan_transfer.benchmark.tune_family import holds_search

    if tuned_record is not None:
        return tuned_record
    if SHIPPED_FAMILY_RECORD.exists() and holds_search(SHIPPED_FAMILY_RECORD, family, size, timesteps):
        return SHIPPED_FAMILY_RECORD
    return None


def _record_name(record: str | os.PathLike | None) -> str | None:
    """How config.json names the record the learning rows read (the shipped one by its package path)."""
    if record is None:
        return None
    if Path(record) == SHIPPED_FAMILY_RECORD:
        return "gan_transfer/benchmark/tuned_family_baselines.json (shipped)"
    return str(record)


def resolved_rows(family: TaskFamily, size: int, timesteps: int, rows: Sequence[str],
                  tuned_record: str | os.PathLike | None = None,
                  priors: Mapping[str, Any] | None = None) -> dict[str, FamilyRow]:
    """The rows to run: the ``prior`` row with the family's layout prior (:func:`family_layout_prior`), the thesis
    rows with their priors (``priors`` by slot, :mod:`gan_transfer.benchmark.family_thesis_rows`), and the
    learning rows with the settings tuned for (family, size, budget) in the record of :func:`effective_record`."""
    from dataclasses import replace

    from gan_transfer.benchmark import family_thesis_rows as thesis

    out = {name: FAMILY_ROWS[name] if name in FAMILY_ROWS else thesis.family_row(name) for name in rows}
    for name, row in out.items():
        if thesis.is_thesis_row(name):
            out[name] = thesis.resolved_row(row, family, size, priors)
        elif row.planner == "prior":
            stem, prior = family_layout_prior(family, size, name)
            out[name] = replace(row, prior=str(stem), prior_sha256=str(prior.metadata["tensors_sha256"]))
    tuned_record = effective_record(family, size, timesteps, tuned_record)
    if tuned_record is None:
        return out
    from gan_transfer.benchmark.tune_family import KIND_ROWS, family_tuned_settings, tuned_row

    for kind, name in KIND_ROWS.items():
        if name in out:
            out[name] = tuned_row(out[name], family_tuned_settings(tuned_record, family, kind, size, timesteps))
    return out


def run_family(family: str | TaskFamily, size: int, timesteps: int, out: str | os.PathLike, n_layouts: int = 20,
               seeds: int = 5, rows: Sequence[str] = tuple(FAMILY_ROWS), progress: bool = False,
               log: Any = None, tuned_record: str | os.PathLike | None = None,
               priors: Mapping[str, Any] | None = None, executor: str | JobRunner = "process",
               workers: int | None = None, address: str | None = None) -> FamilyRun:
    """Run (or resume) every row on one family at one size; one result file per row and seed.

    :param family: a family, a registered name or ``FILE.py:NAME``.
    :param size: the layouts' side.
    :param timesteps: the budget of every run.
    :param out: the parent folder (the family's is ``<out>/<family>_<size>``).
    :param n_layouts: held-out test layouts (an unsplit family: all of them).
    :param seeds: seeds ``0 .. seeds - 1``.
    :param rows: rows of :data:`FAMILY_ROWS`.
    :param progress: progress bars (each job's, where the jobs run in this process).
    :param log: ``print``-like callable for a line per entry and per finished job, or ``None``.
    :param tuned_record: a families tuned-baselines record (``tune-baselines --family``): the learning rows take
        the settings chosen there for this family, size and budget (a search missing from it is an error). ``None``:
        the shipped record (:data:`SHIPPED_FAMILY_RECORD`) where it holds this family, size and budget, else the
        tuned-vanilla settings (the rows' labels say which).
    :param priors: the thesis rows' priors by slot (``"gan"``, ``"conditional"``, ``"any_size"``, ``"mixture"``: a
        checkpoint or a prior), each trained on this family's dataset.
    :param executor: ``"process"`` (a pool of ``workers`` processes; one worker: this process), ``"ray"`` (one Ray
        task per row x seed, a cluster at ``address``), or an open
        :class:`~gan_transfer.benchmark.executor.JobRunner` (:func:`run_families` passes its own). A job is one row on
        every layout for one seed whatever the executor, so the result files are the same with any of them.
    :param workers: processes of the pool (``None``: this process), or the CPUs of a new local Ray.
    :param address: a Ray cluster address (``executor="ray"`` only).
    :return: a :class:`FamilyRun`.
    """
    from gan_transfer.locking import lock_folder

    runner = executor if isinstance(executor, JobRunner) else JobRunner(executor, workers, address)
    runner.check()  # a dead Ray address before any work
    family = resolve_family(family)
    rows = tuple(rows)
    check_rows(family, size, rows, priors)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds is {seeds!r}; expected at least 1")
    if isinstance(n_layouts, bool) or not isinstance(n_layouts, int) or n_layouts < 1:
        raise ValueError(f"n_layouts is {n_layouts!r}; expected at least 1")
    grid = evaluation_grid(timesteps)
    check_entry_size(family, size, n_layouts, runner.at_once(len(rows) * seeds))
    tuned_record = effective_record(family, size, timesteps, tuned_record)  # the record read, once
    specs = resolved_rows(family, size, timesteps, rows, tuned_record, priors)  # a missing search: before any work
    layouts = held_out_layouts(family, size, n_layouts)
    ids = [layout_id(x) for x in layouts]
    _check_thesis_held_out(family, size, specs, ids)  # before the folder is made
    folder = check_output_dir(family_folder(out, family, size), "families results folder")
    t0 = time.perf_counter()
    result = FamilyRun(folder, family, int(size), ids, grid)
    same = json.loads(json.dumps({"family": family.describe(), "size": int(size), "timesteps": int(timesteps),
                                  "layout_ids": ids, "grid": [int(t) for t in grid]}, sort_keys=True, default=str))
    with lock_folder(folder, "families results folder"):
        from gan_transfer.benchmark.family_migrate import migrate_if_legacy

        migrate_if_legacy(folder, family, log)  # a folder of the family's legacy identity is reused, migrated
        earlier = check_family_config(folder / "config.json", same)  # a damaged or foreign config.json: before work
        expect = row_expect(family, layouts, ids, grid)
        hashes = result.hashes
        result.labels.update({name: specs[name].label for name in rows})
        todo: dict[str, list[int]] = {}
        for name in rows:  # every run file checked before any work: a damaged one is recomputed, a foreign one refused
            chash = hashes[name] = config_hash(family, specs[name], timesteps, grid, ids)
            todo[name] = [s for s in range(seeds)
                          if reusable_row_result(result_path(folder, name, s), chash, expect) is None]
            result.reused += [(name, s) for s in range(seeds) if s not in todo[name]]
        n_jobs = sum(len(m) for m in todo.values())
        jobs = row_jobs(family, specs, todo, layouts, grid, f"{family.name} {size}x{size}, {folder}",
                        progress and runner.at_once(n_jobs) == 1)  # bars only where the jobs run here
        if log is not None and jobs:  # a job can take minutes: say what runs before it does
            log(f"{family.name} {size}x{size}: running {len(jobs)} row x seed jobs ({len(ids)} layouts x "
                f"{int(timesteps):,} steps each) on {runner.at_once(len(jobs))} process(es)")
        t1 = time.perf_counter()

        def save(job: Job, arrays: dict[str, np.ndarray]) -> None:  # each result written as soon as it arrives
            write_row_result(result_path(folder, job.row, job.seed), hashes[job.row], ids, grid, arrays)
            result.computed.append((job.row, job.seed))
            if log is not None:
                log(f"{family.name} {size}x{size} {job.row} seed {job.seed}: {float(arrays['seconds']):.1f} s "
                    f"({len(result.computed)}/{len(jobs)} jobs, {time.perf_counter() - t1:.0f} s)")

        try:
            runner.run(jobs, save)
        finally:
            if runner is not executor:
                runner.close()
        config = {**same, "n_layouts": len(ids), "split": bool(family.is_split(size)),
                  "rows": {n: {"label": specs[n].label, "config_hash": hashes[n], "settings": specs[n].settings(),
                               "seeds": int(seeds), "tuned_record": _record_name(tuned_record),
                               **({"prior_checkpoint": _shown_path(specs[n].prior)}
                                  if specs[n].prior is not None else {})}
                           for n in rows}}
        config["rows"] = {**earlier, **config["rows"]}
        write_text_atomic(folder / "config.json", json.dumps(config, indent=2, sort_keys=True, default=str) + "\n")
        result.expect = expect
    result.seconds = time.perf_counter() - t0
    return result


def _shown_path(path: str) -> str:
    """A prior's path as a config records it: relative to the repository when inside it, so a published folder
    names no machine's folders."""
    try:
        return Path(path).resolve().relative_to(REPO).as_posix()
    except ValueError:
        return str(path)


def _check_thesis_held_out(family: TaskFamily, size: int, specs: Mapping[str, FamilyRow], ids: Sequence[str]) -> None:
    """Every thesis row's prior held out from the layouts (by content), before any work."""
    from gan_transfer.benchmark import family_thesis_rows as thesis

    for name, row in specs.items():
        if thesis.is_thesis_row(name):
            thesis.check_held_out(thesis.load_row_prior(family, size, row.spec, row.prior), name, ids)


def _names_entry(name: str, entry: FamilyEntry) -> bool:
    """Whether ``--family name`` names a preset entry: its family as written, or the class after ``FILE.py:``."""
    return name in (entry.family, entry.family.split(":")[-1])


def run_families(preset: FamiliesPreset = FAMILIES_PRESET, out: str | os.PathLike = "runs/benchmark/families",
                 families: Sequence[str] | None = None, n_layouts: int | None = None, seeds: int | None = None,
                 timesteps: int | None = None, rows: Sequence[str] | None = None, publish: bool = False,
                 report: bool = True, progress: bool = False, log: Any = None,
                 tuned_record: str | os.PathLike | None = None,
                 sizes: Sequence[int] | None = None, priors: Mapping[str, Any] | None = None,
                 executor: str | JobRunner = "process", workers: int | None = None,
                 address: str | None = None) -> list[FamilyRun]:
    """Run (or resume) the preset: every family and size, then the cross-family report.

    :param preset: the preset.
    :param out: the parent folder (default under ``runs/``; the published results need ``publish``).
    :param families: only the entries whose family is one of these (names or ``FILE.py:NAME``).
    :param n_layouts: override the layouts per family.
    :param seeds: override the seeds.
    :param timesteps: override every entry's budget.
    :param rows: override the rows.
    :param publish: allow ``out`` inside the published results (:mod:`gan_transfer.publishing`).
    :param report: write the cross-family report and plots.
    :param progress: progress bars.
    :param log: ``print``-like callable for a line per row, or ``None``.
    :param tuned_record: a families tuned-baselines record for the learning rows (:func:`run_family`).
    :param sizes: only these sizes (a family outside the preset runs at these; required when it has several).
    :param priors: the thesis rows' priors by slot (:func:`run_family`).
    :param executor: ``"process"``, ``"ray"`` or an open :class:`~gan_transfer.benchmark.executor.JobRunner`
        (:func:`run_family`); one pool (or Ray session) serves every entry.
    :param workers: processes of the pool (``None`` or 1: this process; the command line: one per core).
    :param address: a Ray cluster address (``executor="ray"`` only).
    :return: one :class:`FamilyRun` per entry.
    """
    from gan_transfer.publishing import check_publish

    out = Path(out)
    check_publish(out, publish, "families results folder")
    check_output_dir(out, "families results folder")
    entries = list(preset.entries)
    if families is not None:
        wanted = set(families)
        entries = [e for e in entries if any(_names_entry(f, e) for f in wanted)]
        extra = [f for f in families if not any(_names_entry(f, e) for e in preset.entries)]
        for f in extra:  # a family not in the preset: at the sizes given (or its only one), the largest budget
            fam = resolve_family(f)
            if sizes is None and len(fam.sizes) != 1:
                raise ValueError(f"task family {fam.name!r} is not in the preset and supports sizes "
                                 f"{list(fam.sizes)}: pass the sizes to run (--sizes)")
            budget = max(e.timesteps for e in preset.entries)
            entries += [FamilyEntry(f, fam.check_size(s), budget) for s in (sizes or fam.sizes)]
    if sizes is not None:
        entries = [e for e in entries if e.size in set(sizes)]
        for f in families or ():  # a preset family at a size of its own the preset lacks: at the largest budget
            if f in extra:
                continue
            # a short name ("ClusteredLake") stands for its entry's family (the example's file, from the repository)
            full = next(e.family for e in preset.entries if _names_entry(f, e))
            fam = resolve_family(full)
            have = {e.size for e in entries if _names_entry(f, e)}
            entries += [FamilyEntry(full, int(s), max(e.timesteps for e in preset.entries)) for s in sizes
                        if int(s) in fam.sizes and int(s) not in have]
    if not entries:
        raise ValueError(f"no family of the preset {preset.name!r} matches {list(families or [])}")
    named = rows is not None
    rows = tuple(preset.rows if rows is None else rows)
    resolved = [(resolve_family(e.family), e) for e in entries]

    def entry_rows(e: FamilyEntry) -> tuple[str, ...]:  # rows named by the caller are all run
        skipped = {name for name, _ in e.skip}
        return rows if named else tuple(r for r in rows if r not in skipped)

    with job_runner(executor, workers, address) as runner:  # one pool for every entry, started when first needed
        runner.check()  # a dead Ray address before any work
        for fam, e in resolved:  # every entry checked before any work (sizes first: they need no prior loaded)
            family_folder(out, fam, e.size)
            n_seeds = seeds or preset.seeds
            check_entry_size(fam, e.size, n_layouts or preset.n_layouts, runner.at_once(len(entry_rows(e)) * n_seeds))
            check_rows(fam, e.size, entry_rows(e), priors)
        for fam, e in resolved:  # a tuned record missing a search fails before any work
            resolved_rows(fam, e.size, int(timesteps or e.timesteps), entry_rows(e), tuned_record, priors)
        runs = []
        for fam, e in resolved:
            if log is not None:
                for name, why in e.skip if not named else ():
                    log(f"{fam.name} {e.size}x{e.size} {name}: left out by the preset ({why}; name it with rows / "
                        "--methods to run it)")
            runs.append(run_family(fam, e.size, int(timesteps or e.timesteps), out, n_layouts or preset.n_layouts,
                                   seeds or preset.seeds, entry_rows(e), progress, log, tuned_record,
                                   priors=priors, executor=runner))
    if report:
        from gan_transfer.benchmark.families_report import write_families_report

        write_families_report(out, runs, rows, preset.n_boot)
    return runs


def preset_summary(preset: FamiliesPreset = FAMILIES_PRESET) -> dict[str, Any]:
    """The preset as plain data."""
    return asdict(preset)


def run_from_args(args: Any) -> int:
    """``gan-transfer benchmark --preset families``: the preset (or its ``--family`` entries), then the report.

    Reads ``--out`` (default ``runs/benchmark/families``), ``--family``, ``--sizes``, ``--seeds``, ``--n-maps``
    (layouts per family), ``--timesteps``, ``--methods`` (rows of :data:`FAMILY_ROWS`), ``--tuned-record``,
    ``--executor``, ``--workers``, ``--address``, ``--publish`` and ``--quiet``; the flags of other presets are
    refused. With ``--cross-check N``: the families
    cross-check instead, on N layouts per family
    (:func:`gan_transfer.benchmark.families_crosscheck.run_from_args`).
    """
    from gan_transfer.benchmark import family_thesis_rows as thesis
    from gan_transfer.benchmark.executor import command_workers

    # the slots the named thesis rows fill take their flags; every other prior flag is refused
    slots = {thesis.THESIS_ROWS[m].prior for m in (args.methods or ()) if thesis.is_thesis_row(m)}
    if slots and args.cross_check:
        raise ValueError("the thesis rows (" + ", ".join(m for m in args.methods if thesis.is_thesis_row(m)) + ") do "
                         "not run in --preset families --cross-check")
    given = {"gan": None if args.prior == "default" else args.prior, "conditional": args.conditional_prior,
             "any_size": args.any_size_prior, "mixture": args.mixture_prior}
    priors = {slot: value for slot, value in given.items() if slot in slots and value is not None}
    for flag, value in (("--mixture-prior", None if "mixture" in slots else args.mixture_prior),
                        ("--extra-prior", args.extra_prior),
                        ("--eval-every", args.eval_every), ("--compare", args.compare),
                        ("--prior-4x4", args.prior_4x4),
                        ("--conditional-prior", None if "conditional" in slots else args.conditional_prior),
                        ("--any-size-prior", None if "any_size" in slots else args.any_size_prior),
                        ("--device", args.device),
                        ("--prior", None if args.prior == "default" or "gan" in slots else args.prior),
                        ("--torch-threads", None if args.torch_threads == 1 else args.torch_threads),
                        *((("--n-maps", args.n_maps),) if args.cross_check else ())):
        if value is not None:  # refused, never silently ignored
            raise ValueError(f"{flag} does not apply to --preset families{' --cross-check' * bool(args.cross_check)} "
                             "(its grid, rows and priors are its own; the prior row uses the family's layout prior; "
                             "a thesis row named with --methods takes its prior's flag)")
    if args.cross_check and (args.executor != "process" or args.address is not None or args.workers is not None):
        raise ValueError("--executor, --address and --workers do not apply to --preset families --cross-check (it "
                         "runs in one process)")
    if args.cross_check:
        from gan_transfer.benchmark.families_crosscheck import run_from_args as run_crosscheck

        return run_crosscheck(args)
    from gan_transfer.benchmark.families_table import results_table
    from gan_transfer.progress import ProgressLog

    out = Path(args.out or "runs/benchmark/families")
    runs = run_families(out=out, families=args.family, n_layouts=args.n_maps,
                        seeds=args.seeds, timesteps=args.timesteps, rows=list(args.methods) if args.methods else None,
                        publish=args.publish, progress=not args.quiet,
                        log=ProgressLog("benchmark", enabled=not args.quiet), tuned_record=args.tuned_record,
                        sizes=args.sizes, priors=priors, executor=args.executor, workers=command_workers(args.workers),
                        address=args.address)
    for run in runs:
        print(f"{run.family.name} {run.size}x{run.size}  {run.folder} ({len(run.computed)} row x seed results "
              f"computed, {len(run.reused)} reused, {run.seconds:.0f} s)")
    # the closing table: read from the summary the report just wrote (the report's own figures)
    print("\n" + results_table(out / "summary.csv", [(run.family.name, run.size) for run in runs]))
    print(f"\nreport   {out / 'report.md'}")
    return 0
