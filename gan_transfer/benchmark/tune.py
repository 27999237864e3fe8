"""Selection on record: the conditional prior's and ``cond_pull``'s settings searched on validation maps only.

:func:`run_tune` (``gan-transfer tune``) trains one experience-conditioned prior per ``l1_weight`` of a
grid (every other training setting as in the shipped prior's command, the same seed), runs the
benchmark's ``cond_pull`` row with each (``proposal_beta``, ``requery_every``, ``requery_samples``) of
the grid on the lockstep engine (:func:`gan_transfer.benchmark.methods.run_method`), on the priors'
*validation* maps (carved from the dataset's train split by
:meth:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN.fit`, never fitted; a test map is
refused), and scores each setting by its cumulative regret of exact greedy success over the budget.
The whole search (grid, commands, package version, dataset hash, per-setting per-run regret and final
success, the rule and the winner) goes to one JSON record, written atomically; the success curves go
beside it in a small compressed ``.npz`` when they fit :data:`CURVES_MAX_BYTES`.

The work folder holds what a rerun reuses, so an interrupted search resumes where it stopped:
``<work>/priors/l1w<w>/<name>.{safetensors,json}`` (one prior per ``l1_weight``, reused when its
command and dataset hash match) and ``<work>/runs/<setting>__seed<k>.npz`` (the benchmark's result
files, reused when their configuration hash matches). Everything is seeded, so the record is
deterministic; its ``timing`` is read back from the files, and a rerun that changes nothing leaves the
record's bytes as they were (a prior remade from it keeps a valid sha256).

The winner is remade by ``gan-transfer train-conditional-prior ... --selection-record RECORD`` (the
record's ``winner.remake_command``): :func:`selection_fields` checks that the command trains the
record's winner on the record's dataset, and the prior's JSON then names the record and its sha256
(``training.selection_record``, ``training.selection_record_sha256``), which :func:`check_selection`
verifies.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import os
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.methods import JobConfig
from gan_transfer.benchmark.metrics import bootstrap_difference, bootstrap_mean, cumulative_regret
from gan_transfer.benchmark.priors import check_held_out, prior_id
from gan_transfer.benchmark.runner import cached_runs
from gan_transfer.benchmark.specs import METHOD_SPECS, PRESETS, MethodSpec
from gan_transfer.envs.maps import as_map
from gan_transfer.envs.model import optimal_value
from gan_transfer.hyperparameters import DivergedError, check_sample_count, check_setting
from gan_transfer.jsonio import parse_json, read_json
from gan_transfer.outputs import atomic_write, check_output_dir, check_output_file, write_text_atomic
from gan_transfer.version import __version__

SELECTION_FORMAT = "gan_transfer.conditional_selection"
SELECTION_FORMAT_VERSION = 1
#: the benchmark row the search scores
ROW = "cond_pull"
#: the grid's keys: the prior's ``l1_weight``, then the method's settings
GRID_KEYS = ("l1_weight", "proposal_beta", "requery_every", "requery_samples")
#: the shipped prior's ``l1_weight`` (the code's default is 100)
SHIPPED_L1_WEIGHT = 1000.0
#: the shipped setting: what a grid key left out takes
SHIPPED_SETTING: Mapping[str, Any] = MappingProxyType({
    "l1_weight": SHIPPED_L1_WEIGHT,
    "proposal_beta": presets.CONDITIONAL["proposal_beta"],
    "requery_every": presets.CONDITIONAL["requery_every"],
    "requery_samples": presets.CONDITIONAL["requery_samples"],
})
#: the default grid: 2 priors x 3 pulls x 1 x 1 = 6 settings
DEFAULT_GRID: Mapping[str, tuple[Any, ...]] = MappingProxyType({
    "l1_weight": (100.0, 1000.0),
    "proposal_beta": (0.05, 0.1, 0.2),
    "requery_every": (10,),
    "requery_samples": (8,),
})
RULE = ("the setting with the lowest mean cumulative regret of cond_pull (the exact optimum's success minus the "
        "exact greedy success, area over 0-T timesteps, in success x 1k timesteps) over the validation maps x "
        "seeds; an exact tie goes to the first setting in grid order")
#: curves are written beside the record only when their compressed file is at most this large
CURVES_MAX_BYTES = 512 * 1024
#: the record's figures are rounded to this many decimals (far below their noise; a stable file)
DECIMALS = 6
_N_BOOT = 2000


@dataclass(frozen=True)
class Setting:
    """One point of the grid.

    :param l1_weight: the prior's L1 weight (one prior is trained per value).
    :param proposal_beta: ``cond_pull``'s step toward the proposal.
    :param requery_every: episodes between two queries of the prior.
    :param requery_samples: generated tables per query (the best by the discriminator is kept).
    """

    l1_weight: float
    proposal_beta: float
    requery_every: int
    requery_samples: int

    @property
    def name(self) -> str:
        """A file-safe name, e.g. ``l1w1000_beta0p1_every10_best8``."""
        return (f"l1w{_num(self.l1_weight)}_beta{_num(self.proposal_beta)}_every{self.requery_every}"
                f"_best{self.requery_samples}")

    def spec(self) -> MethodSpec:
        """The benchmark's ``cond_pull`` row with this setting's values (its other settings unchanged)."""
        return replace(METHOD_SPECS[ROW], name=self.name, label=f"{ROW} ({self.name})",
                       proposal_beta=self.proposal_beta, requery_every=self.requery_every,
                       requery_samples=self.requery_samples)


def _num(x: float) -> str:
    return f"{x:.12g}".replace(".", "p").replace("-", "m").replace("+", "")


@dataclass(frozen=True)
class PriorTraining:
    """The prior's training settings other than ``l1_weight`` (defaults: the shipped prior's command).

    :param epochs: passes over the fitted maps.
    :param batch_size: real pairs per step.
    :param seed: seed of the weights, the validation split, the masks and the noise.
    :param learning_rate: Adam step size.
    :param val_fraction: share of the train split held out as validation maps (the search's maps).
    :param masks_per_map: simulated exploration masks per map.
    :param generator_hidden: the generator's hidden widths.
    :param discriminator_hidden: the discriminator's hidden widths.
    :param z_dim: size of the generator's noise.
    :param threads: torch CPU threads while training (1: the shipped prior's, reproducible).
    """

    epochs: int = 300
    batch_size: int = 256
    seed: int = 0
    learning_rate: float = 1e-3
    val_fraction: float = 0.1
    masks_per_map: int = 16
    generator_hidden: tuple[int, ...] = (256, 256)
    discriminator_hidden: tuple[int, ...] = (256, 256)
    z_dim: int = 32
    threads: int = 1

    def __post_init__(self) -> None:
        for name in ("epochs", "masks_per_map", "z_dim", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} is {value!r}; expected an integer >= 1")
        if not 0.0 < float(self.val_fraction) < 1.0:
            raise ValueError(f"val_fraction is {self.val_fraction}; the search needs validation maps, so expected a "
                             "value in (0, 1)")
        object.__setattr__(self, "generator_hidden", tuple(int(h) for h in self.generator_hidden))
        object.__setattr__(self, "discriminator_hidden", tuple(int(h) for h in self.discriminator_hidden))
        object.__setattr__(self, "learning_rate", float(self.learning_rate))
        object.__setattr__(self, "val_fraction", float(self.val_fraction))

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain JSON data (lists for the widths)."""
        d = asdict(self)
        d["generator_hidden"] = list(self.generator_hidden)
        d["discriminator_hidden"] = list(self.discriminator_hidden)
        return d

    def command(self, dataset: str, l1_weight: float, out: str, name: str, selection_record: str | None = None) -> str:
        """The ``gan-transfer train-conditional-prior`` command line that trains this prior, as that command
        records itself.

        :param dataset: the dataset folder as given.
        :param l1_weight: the prior's L1 weight.
        :param out: the output folder.
        :param name: the checkpoint's stem.
        :param selection_record: the selection record the prior names (``--selection-record``), if any.
        :return: the command line.
        """
        widths = lambda ws: " ".join(map(str, ws))  # noqa: E731
        cmd = (f"gan-transfer train-conditional-prior --dataset {dataset} --epochs {self.epochs} "
               f"--batch-size {self.batch_size} --seed {self.seed} --l1-weight {float(l1_weight)} "
               f"--learning-rate {self.learning_rate} --val-fraction {self.val_fraction} "
               f"--masks-per-map {self.masks_per_map} --generator-hidden {widths(self.generator_hidden)} "
               f"--discriminator-hidden {widths(self.discriminator_hidden)} --z-dim {self.z_dim} "
               f"--threads {self.threads} --out {out} --name {name}")
        return cmd + (f" --selection-record {selection_record}" if selection_record else "")


# ------------------------------------------------------------------------------------------- the grid
def parse_grid(value: str | os.PathLike | Mapping[str, Any] | None = None) -> dict[str, tuple[Any, ...]]:
    """A grid from JSON text, a JSON file or a mapping; a key left out takes the shipped setting's value.

    :param value: ``None`` (:data:`DEFAULT_GRID`), JSON text such as ``'{"l1_weight": [100, 1000]}'``, the
        path of a file holding it, or a mapping. Each key of :data:`GRID_KEYS` maps to a list of distinct
        values (a bare number is a list of one): ``l1_weight`` and ``proposal_beta`` finite numbers >= 0,
        ``requery_every`` and ``requery_samples`` integers >= 1.
    :return: ``{key: values}`` for every key of :data:`GRID_KEYS`, in the order given.
    :raises ValueError: naming the key and the value that is wrong.
    """
    if value is None:
        return {k: tuple(v) for k, v in DEFAULT_GRID.items()}
    if isinstance(value, (str, os.PathLike)):
        text = str(value)
        value = parse_json(text, "--grid", max_depth=3) if text.lstrip().startswith("{") else read_json(text, "grid")
    if not isinstance(value, Mapping):
        raise ValueError(f"the grid must be a JSON object of {GRID_KEYS}, got {type(value).__name__}")
    unknown = sorted(set(value) - set(GRID_KEYS))
    if unknown:
        raise ValueError(f"the grid has unknown keys {unknown}; expected keys among {GRID_KEYS}")
    grid: dict[str, tuple[Any, ...]] = {}
    for key in GRID_KEYS:
        raw = value.get(key, [SHIPPED_SETTING[key]])
        values = list(raw) if isinstance(raw, (list, tuple)) else [raw]
        if not values:
            raise ValueError(f"the grid's {key!r} is empty; give at least one value")
        grid[key] = tuple(_grid_value(key, v) for v in values)
        if len(set(grid[key])) != len(grid[key]):
            raise ValueError(f"the grid's {key!r} repeats a value: {list(values)}")
    return grid


def _grid_value(key: str, v: Any) -> float | int:
    if key in ("requery_every", "requery_samples"):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"the grid's {key!r} holds {v!r}; expected integers >= 1")
        if key == "requery_samples":
            check_sample_count(v, f"the grid's {key!r}")
        return int(v)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        raise ValueError(f"the grid's {key!r} holds {v!r}; expected finite numbers >= 0")
    return float(check_setting(key, v, f"the grid's {key!r}"))  # bounded as the agents bound it (before any work)


def grid_settings(grid: Mapping[str, Sequence[Any]]) -> list[Setting]:
    """Every setting of a grid (:func:`parse_grid`'s), ``l1_weight`` outermost, in the grid's order.

    :param grid: ``{key: values}``.
    :return: the settings.
    """
    settings = [Setting(*combo) for combo in itertools.product(*(grid[k] for k in GRID_KEYS))]
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        raise ValueError(f"two settings of the grid share a name ({names}); use values that differ more")
    return settings


# ------------------------------------------------------------------------------------------- the maps
def check_validation_maps(ids: Sequence[str], prior: Any, dataset: Any) -> None:
    """Refuse any map that is not one of the prior's validation maps: a test map of the prior or of the
    dataset above all, or a map the prior was fitted on.

    :param ids: the map ids the search would use.
    :param prior: a conditional prior (its ``val_map_ids``, ``test_map_ids`` and ``train_map_ids``).
    :param dataset: the dataset (its test split).
    :raises ValueError: naming how many maps are wrong and one of them.
    """
    ids = [str(i) for i in ids]
    if not ids:
        raise ValueError("no validation maps: the search runs on the prior's validation maps only (val_fraction > 0)")
    test = set(prior.test_map_ids) | {str(dataset.map_ids[i]) for i in np.asarray(dataset.test_idx)}
    bad = sorted(set(ids) & test)
    if bad:
        raise ValueError(f"{len(bad)} of the {len(ids)} maps are test maps (e.g. {bad[0]}): the search runs on "
                         "validation maps only, never on the test split")
    outside = sorted(set(ids) - set(prior.val_map_ids))
    if outside:
        raise ValueError(f"{len(outside)} of the {len(ids)} maps are not validation maps of the prior (e.g. "
                         f"{outside[0]}); the search runs on the prior's validation maps only")
    check_held_out(prior, ids)  # and never on a map the prior was fitted on


def validation_ids(priors: Mapping[float, Any], dataset: Any, n_maps: int | None = None, seed: int = 0) -> list[str]:
    """The search's maps: the priors' validation maps (every prior must hold the same), or a fixed random
    subset of ``n_maps`` of them; each checked by :func:`check_validation_maps`.

    :param priors: ``{l1_weight: prior}``.
    :param dataset: the dataset the priors were trained on.
    :param n_maps: how many (``None``: all).
    :param seed: seed of the subset.
    :return: the ids, sorted.
    """
    first, *others = priors.values()
    ids = sorted(first.val_map_ids)
    if any(sorted(p.val_map_ids) != ids for p in others):
        raise ValueError("the priors hold different validation maps; train them with the same seed and val_fraction")
    if n_maps is not None:
        if isinstance(n_maps, bool) or not isinstance(n_maps, int) or not 1 <= n_maps <= len(ids):
            raise ValueError(f"n_maps is {n_maps!r}; the priors hold {len(ids)} validation maps")
        pick = np.sort(np.random.default_rng(seed).choice(len(ids), n_maps, replace=False))
        ids = [ids[i] for i in pick]
    for p in priors.values():
        check_validation_maps(ids, p, dataset)
    return ids


# ------------------------------------------------------------------------------------------- the search
@dataclass
class TuneResult:
    """What :func:`run_tune` returns.

    :param record: the record (as written).
    :param path: the record's file.
    :param curves: the curves' file beside it (``None``: too large, kept in the work folder only).
    :param winner: the winning setting.
    :param computed: ``(setting, seed)`` runs computed by this call.
    :param reused: ``(setting, seed)`` runs read from the work folder.
    :param trained: the ``l1_weight`` values whose prior this call trained.
    """

    record: dict[str, Any]
    path: Path
    curves: Path | None
    winner: Setting
    computed: list[tuple[str, int]] = field(default_factory=list)
    reused: list[tuple[str, int]] = field(default_factory=list)
    trained: list[float] = field(default_factory=list)


def _check_same_search(record_path: Path, grid: Mapping[str, Any], training: PriorTraining, timesteps: int,
                       eval_every: int, seeds: int, ds: Any) -> None:
    """Refuse to replace a record of another search: its grid, training, budget or dataset differ from these."""
    previous = read_json(record_path, "the record")
    budget = previous.get("budget") if isinstance(previous.get("budget"), dict) else {}
    dataset = previous.get("dataset") if isinstance(previous.get("dataset"), dict) else {}
    mine = {"grid": {k: list(v) for k, v in grid.items()}, "training": training.as_dict(),
            "timesteps": timesteps, "eval_every": eval_every, "seeds": list(range(seeds)), "data": _data_hash(ds)}
    theirs = {"grid": previous.get("grid"), "training": previous.get("training"),
              "timesteps": budget.get("timesteps"), "eval_every": budget.get("eval_every"),
              "seeds": budget.get("seeds"), "data": dataset.get("data_sha256")}
    differ = [k for k in mine if json.loads(json.dumps(mine[k])) != theirs[k]]
    if differ:
        raise ValueError(f"the record {str(record_path)!r} holds another search (its {', '.join(differ)} differ); "
                         "choose another --record or pass --overwrite to replace it")


def _data_hash(ds: Any) -> str:
    from gan_transfer.prior.base import data_sha256

    return data_sha256(ds.q_tables, [str(i) for i in ds.map_ids])


def _prior(ds: Any, training: PriorTraining, l1_weight: float, stem: Path, dataset_path: str,
           dataset_command: str | None, progress: bool) -> tuple[Any, bool]:
    """The prior of one ``l1_weight``: reused from ``stem`` when its command and data match, else trained."""
    import torch

    from gan_transfer.prior.checkpoint import checkpoint_paths
    from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN, load_conditional_prior

    command = training.command(dataset_path, l1_weight, stem.parent.as_posix(), stem.name)
    if checkpoint_paths(stem)[1].is_file():
        prior = load_conditional_prior(stem)
        wrong = _differences(prior, training, l1_weight, _data_hash(ds))
        if wrong:
            raise ValueError(f"{stem}.json was trained with other settings ({', '.join(wrong)}); use another work "
                             "folder or delete it")
        return prior, False
    prior = ConditionalPolicyGAN(size=ds.size, generator_hidden=training.generator_hidden,
                                 discriminator_hidden=training.discriminator_hidden, z_dim=training.z_dim,
                                 l1_weight=l1_weight)
    previous = torch.get_num_threads()
    torch.set_num_threads(training.threads)
    try:
        prior.fit(ds, epochs=training.epochs, batch_size=training.batch_size, seed=training.seed,
                  val_fraction=training.val_fraction, masks_per_map=training.masks_per_map,
                  learning_rate=training.learning_rate, progress_bar=progress, command=command)
    finally:
        torch.set_num_threads(previous)
    if dataset_command:
        prior.dataset_info["command"] = dataset_command
    prior.save(stem)
    return prior, True


def _differences(prior: Any, training: PriorTraining, l1_weight: float, data_hash: str) -> list[str]:
    """What differs between a stored prior and the one these settings would train (names of the fields)."""
    info = prior.training_info or {}
    found = {"l1_weight": float(prior.l1_weight), "generator_hidden": list(prior.generator_hidden),
             "discriminator_hidden": list(prior.discriminator_hidden), "z_dim": prior.z_dim,
             "threads": info.get("torch_threads"), "data_sha256": (prior.dataset_info or {}).get("data_sha256"),
             **{k: info.get(k) for k in ("epochs", "batch_size", "seed", "learning_rate", "val_fraction",
                                         "masks_per_map")}}
    wanted = {**training.as_dict(), "l1_weight": float(l1_weight), "data_sha256": data_hash}
    return [k for k in found if found[k] != wanted[k]]


def _runs(setting: Setting, prior: Any, maps: list, ids: list[str], seeds: list[int], cfg: JobConfig, work: Path,
          progress: bool) -> tuple[dict[int, dict[str, np.ndarray]], list[int]]:
    """One setting's result per seed: read from the work folder when finished there, else computed and saved."""
    return cached_runs(setting.spec(), maps, ids, seeds, cfg, prior, prior_id(prior), work, "setting", progress)


def _round(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [round(float(v), DECIMALS) for v in x]
    return round(float(x), DECIMALS)


def _interval(iv: Any) -> dict[str, float]:
    return {"mean": _round(iv.value), "low": _round(iv.low), "high": _round(iv.high)}


def run_tune(
    dataset: Any,
    grid: str | os.PathLike | Mapping[str, Any] | None = None,
    training: PriorTraining | None = None,
    timesteps: int = 20_000,
    eval_every: int = 1000,
    seeds: int = 2,
    n_maps: int | None = None,
    work: str | os.PathLike | None = None,
    record: str | os.PathLike | None = None,
    name: str | None = None,
    command: str | None = None,
    dataset_command: str | None = None,
    note: str | None = None,
    progress: bool = False,
    publish: bool = False,
    overwrite: bool = False,
) -> TuneResult:
    """Search the conditional prior's and ``cond_pull``'s settings on validation maps and write the record.

    :param dataset: the dataset folder (or a loaded ``Dataset``) the priors train on.
    :param grid: the grid (:func:`parse_grid`; ``None``: :data:`DEFAULT_GRID`).
    :param training: the priors' other training settings (``None``: the shipped command's).
    :param timesteps: the budget T of every run; the regret is the area over 0-T.
    :param eval_every: timesteps between two exact evaluations.
    :param seeds: seeds per setting (0, 1, ...).
    :param n_maps: use a fixed random subset of this many validation maps (``None``: all).
    :param work: the work folder of priors and runs, reused on a rerun (default ``runs/tune/<name>``).
    :param record: the record's path (default ``<work>/<name>_selection.json``).
    :param name: the prior's checkpoint stem (default ``conditional_<n>x<n>``).
    :param command: the command line that ran this, recorded.
    :param dataset_command: the command that made the dataset, recorded (and in the priors' JSON).
    :param note: free text recorded beside the budget (e.g. why it is smaller than the default).
    :param progress: progress bars.
    :param publish: allow ``work`` or ``record`` inside the published results or the package (e.g. the shipped
        prior's ``gan_transfer/prior/pretrained/conditional_4x4_selection.json``; :mod:`gan_transfer.publishing`);
        refused otherwise, before any work.
    :param overwrite: replace a record of another search (another grid, training, budget or dataset) at
        ``record``; without it such a record is refused before any work (the same search's record is
        rewritten: a rerun resumes).
    :return: a :class:`TuneResult`.
    """
    from gan_transfer.dataset import load_dataset
    from gan_transfer.dataset.build import default_max_steps
    from gan_transfer.publishing import check_publish

    for path, what in ((work, "the work folder (--work)"), (record, "the record (--record)")):
        if path is not None:
            check_publish(path, publish, what)

    grid_values = parse_grid(grid)
    settings = grid_settings(grid_values)
    training = training or PriorTraining()
    for label, v, low in (("timesteps", timesteps, 1), ("eval_every", eval_every, 1), ("seeds", seeds, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"{label} is {v!r}; expected an integer >= {low}")
    if timesteps % eval_every:
        raise ValueError(f"timesteps ({timesteps}) must be a multiple of eval_every ({eval_every})")
    from_path = isinstance(dataset, (str, os.PathLike))
    ds = load_dataset(dataset) if from_path else dataset
    where = dataset if from_path else getattr(ds, "path", None)
    if where is None:
        raise ValueError("the dataset has no folder (its path is recorded in the priors' commands); save it first")
    dataset_path = Path(where).as_posix()
    name = name or f"conditional_{ds.size}x{ds.size}"
    if not name or Path(name).name != name:
        raise ValueError(f"name {name!r} must be a file name (no folder part)")
    work = check_output_dir(work if work is not None else Path("runs") / "tune" / name, "the work folder")
    record_path = check_output_file(record if record is not None else work / f"{name}_selection.json", "the record")
    if record_path.is_file() and not overwrite:
        _check_same_search(record_path, grid_values, training, timesteps, eval_every, seeds, ds)

    priors: dict[float, Any] = {}
    stems = {l1: work / "priors" / f"l1w{_num(l1)}" / name for l1 in dict.fromkeys(s.l1_weight for s in settings)}
    trained: list[float] = []
    for l1, stem in stems.items():
        priors[l1], new = _prior(ds, training, l1, stem, dataset_path, dataset_command, progress)
        if new:
            trained.append(l1)
    ids = validation_ids(priors, ds, n_maps)
    maps = [as_map(i) for i in ids]
    base = PRESETS["conditional"]
    cfg = JobConfig(timesteps, eval_every, tuple(base.search_ns), base.search_episodes, base.search_exact_max,
                    base.hybrid_n, base.hybrid_exact_n, max_steps=default_max_steps(ds.size))
    optimum = optimal_value(maps, "sparse", cfg.max_steps)
    seed_list = list(range(seeds))
    rows, curves, computed, reused, failed = [], [], [], [], []
    for setting in settings:
        try:
            per_seed, missing = _runs(setting, priors[setting.l1_weight], maps, ids, seed_list, cfg, work, progress)
        except DivergedError as err:  # a table turned NaN or infinite: the setting failed, never a winner
            failed.append({"name": setting.name, **asdict(setting), "error": str(err)})
            continue
        computed += [(setting.name, s) for s in missing]
        reused += [(setting.name, s) for s in seed_list if s not in missing]
        success = np.stack([per_seed[s]["success"] for s in seed_list], axis=1)  # [M, S, T]
        rows.append((setting, per_seed, success))
        curves.append(success)
    if not rows:
        raise DivergedError(f"every setting of the grid diverged; the first: {failed[0]['error']}")
    settings = [setting for setting, _, _ in rows]  # the failed ones are listed apart
    regrets = [cumulative_regret(cfg.grid, success, optimum) for _, _, success in rows]  # [M, S] each
    means = np.array([r.mean() for r in regrets])
    win = int(np.argmin(means))  # the first among exact ties
    winner = settings[win]
    body = _record(settings, rows, regrets, win, grid_values, training, ds, dataset_path, dataset_command, priors,
                   stems, ids, cfg, seed_list, command, note, record_path, name)
    record_path.parent.mkdir(parents=True, exist_ok=True)
    curves_path = _write_curves(record_path, settings, np.stack(curves), cfg.grid, ids)
    body["curves"] = None if curves_path is None else curves_path.name
    if failed:
        body["failed"] = failed
    text = json.dumps(body, indent=2, sort_keys=True, allow_nan=False) + "\n"
    if not (record_path.is_file() and record_path.read_text() == text):  # unchanged: keep its bytes (and sha256)
        write_text_atomic(record_path, text)
    return TuneResult(body, record_path, curves_path, winner, computed, reused, trained)


def _record(settings: list[Setting], rows: list, regrets: list[np.ndarray], win: int, grid: Mapping[str, Any],
            training: PriorTraining, ds: Any, dataset_path: str, dataset_command: str | None,
            priors: Mapping[float, Any], stems: Mapping[float, Path], ids: list[str], cfg: JobConfig,
            seeds: list[int], command: str | None,
            note: str | None, record_path: Path, name: str) -> dict[str, Any]:
    """The record's content (everything but the curves' file name)."""
    from gan_transfer.prior.checkpoint import ids_sha256, read_metadata

    winner = settings[win]
    out_settings, timing = [], {}
    for (setting, per_seed, success), regret in zip(rows, regrets):
        final = success[..., -1]
        runs = [{"seed": s, "regret_mean": _round(regret[:, i].mean()),
                 "final_success_mean": _round(final[:, i].mean()), "regret": _round(regret[:, i]),
                 "final_success": _round(final[:, i])} for i, s in enumerate(seeds)]
        out_settings.append({
            "name": setting.name, **asdict(setting),
            "shipped": asdict(setting) == dict(SHIPPED_SETTING),
            "prior": f"l1w{_num(setting.l1_weight)}",
            "config_hash": str(per_seed[seeds[0]]["config_hash"]),
            "regret": _interval(bootstrap_mean(regret, n_boot=_N_BOOT, rng=0)),
            "final_success": _interval(bootstrap_mean(final, n_boot=_N_BOOT, rng=0)),
            "regret_minus_winner": _interval(bootstrap_difference(regret, regrets[win], n_boot=_N_BOOT, rng=0)),
            "runs": runs,
        })
        timing[setting.name] = round(sum(float(per_seed[s]["seconds"]) for s in seeds), 1)
    first = next(iter(priors.values()))
    prior_rows = {}
    for l1, p in priors.items():
        tensors_sha = read_metadata(stems[l1])[1].get("tensors_sha256")
        prior_rows[f"l1w{_num(l1)}"] = {"l1_weight": l1, "command": p.training_info.get("command"),
                                        "tensors_sha256": tensors_sha, "prior_id": prior_id(p),
                                        "final": p.training_info.get("final")}
    out_folder = record_path.parent.as_posix()
    return {
        "format": SELECTION_FORMAT,
        "format_version": SELECTION_FORMAT_VERSION,
        "package_version": __version__,
        "what": f"the conditional prior's l1_weight and {ROW}'s settings, searched on validation maps only",
        "command": command,
        "dataset": {"path": dataset_path, "command": dataset_command, "data_sha256": _data_hash(ds),
                    "data_sha256_of": "float64 q_tables bytes, then the map ids joined by newlines",
                    "n_maps": int(ds.n_maps) if hasattr(ds, "n_maps") else len(ds.map_ids),
                    "n_fit": len(first.train_map_ids), "n_val": len(first.val_map_ids),
                    "n_test": len(first.test_map_ids), "val_ids_sha256": ids_sha256(first.val_map_ids),
                    "test_ids_sha256": ids_sha256(first.test_map_ids)},
        "grid": {k: list(v) for k, v in grid.items()},
        "training": training.as_dict(),
        "method": {"row": ROW, "settings": {k: v for k, v in _spec_fields(winner.spec()).items()
                                            if k not in GRID_KEYS}},
        "budget": {"timesteps": cfg.timesteps, "eval_every": cfg.eval_every, "seeds": seeds, "n_maps": len(ids),
                   "max_steps": cfg.max_steps, "maps": "the priors' validation maps (carved from the train split by "
                   "ConditionalPolicyGAN.fit, never fitted); test maps are refused", "note": note},
        "maps": {"ids": ids, "ids_sha256": ids_sha256(ids)},
        "priors": prior_rows,
        "settings": out_settings,
        "rule": RULE,
        "winner": {"name": winner.name, **asdict(winner), "shipped": asdict(winner) == dict(SHIPPED_SETTING),
                   "prior": f"l1w{_num(winner.l1_weight)}",
                   "tensors_sha256": prior_rows[f"l1w{_num(winner.l1_weight)}"]["tensors_sha256"],
                   "remake_command": training.command(dataset_path, winner.l1_weight, out_folder, name,
                                                      selection_record=record_path.as_posix())},
        "timing": {"seconds_per_setting": timing, "prior_training_seconds":
                   {f"l1w{_num(l1)}": p.training_info.get("seconds") for l1, p in priors.items()},
                   "note": "read back from the work folder's files (the prior's fit; a setting's runs)"},
    }


def _spec_fields(spec: MethodSpec) -> dict[str, Any]:
    from gan_transfer.benchmark.specs import spec_settings

    return spec_settings(spec, presentation=False)


def _write_curves(record_path: Path, settings: list[Setting], success: np.ndarray, grid: np.ndarray,
                  ids: list[str]) -> Path | None:
    """The success curves ``[setting, map, seed, T]`` (float32) beside the record, when small; a stable file
    (fixed zip dates), left as it is when unchanged."""
    path = record_path.with_name(record_path.stem + "_curves.npz")
    arrays = {"settings": np.array([s.name for s in settings]), "map_ids": np.array(ids),
              "grid": np.asarray(grid, dtype=np.int64), "success": success.astype(np.float32)}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    data = buf.getvalue()
    if len(data) > CURVES_MAX_BYTES:
        return None
    if not (path.is_file() and path.read_bytes() == data):
        atomic_write(path, lambda fh: fh.write(data))
    return path


# ------------------------------------------------------------------------------------------- the remake
def read_record(path: str | os.PathLike) -> dict[str, Any]:
    """A selection record, its format checked.

    :param path: the record's file.
    :return: the record.
    :raises ValueError: not a selection record (or of another version).
    """
    rec = read_json(path, "selection record", max_bytes=16 << 20)
    if rec.get("format") != SELECTION_FORMAT or rec.get("format_version") != SELECTION_FORMAT_VERSION:
        raise ValueError(f"selection record {path}: format {rec.get('format')!r} version "
                         f"{rec.get('format_version')!r}; expected {SELECTION_FORMAT!r} version "
                         f"{SELECTION_FORMAT_VERSION}")
    for key in ("winner", "training", "dataset"):
        if not isinstance(rec.get(key), dict):
            raise ValueError(f"selection record {path}: field {key!r} is missing or not an object")
    return rec


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def selection_fields(record: str | os.PathLike, l1_weight: float, training: PriorTraining,
                     data_sha256: str) -> dict[str, str]:
    """The fields a prior remade from a selection record adds to its ``training`` metadata, once it is
    checked that the prior is the record's winner trained as the record says on the record's dataset.

    :param record: the record, named relative to the repository root (that name is recorded).
    :param l1_weight: the prior's L1 weight.
    :param training: its other training settings.
    :param data_sha256: the dataset's hash (:func:`gan_transfer.prior.base.data_sha256`).
    :return: ``{"selection_record": <the name given>, "selection_record_sha256": <its file's sha256>}``.
    :raises ValueError: a record named by an absolute path, or a prior other than the record's winner.
    """
    path = Path(record)
    if path.is_absolute() or ".." in path.parts:
        raise ValueError(f"--selection-record {record}: name the record by its path relative to the repository "
                         "root (the prior's JSON records that name)")
    rec = read_record(path)
    winner, problems = rec["winner"], []
    if float(winner.get("l1_weight", math.nan)) != float(l1_weight):
        problems.append(f"--l1-weight {float(l1_weight)} (the winner's is {winner.get('l1_weight')})")
    for key, value in training.as_dict().items():
        if rec["training"].get(key) != value:
            flag = "--" + key.replace("_", "-")
            problems.append(f"{flag} {value} (the record's is {rec['training'].get(key)})")
    if rec["dataset"].get("data_sha256") != data_sha256:
        problems.append("the dataset (its data_sha256 is not the record's)")
    if problems:
        raise ValueError(f"selection record {record}: this command does not train the record's winner: "
                         + "; ".join(problems))
    for key in GRID_KEYS[1:]:
        if winner.get(key) != presets.CONDITIONAL[key]:
            warnings.warn(f"the record's winner has {key} {winner.get(key)}, but presets.CONDITIONAL has "
                          f"{presets.CONDITIONAL[key]}: cond_pull does not run the selected setting", stacklevel=2)
    return {"selection_record": path.as_posix(), "selection_record_sha256": _sha256_file(path)}


def _package_root() -> Path:
    """The folder that holds the ``gan_transfer`` package (the repository root, or site-packages)."""
    return Path(__file__).resolve().parents[2]


def check_selection(prior: Any, root: str | os.PathLike | None = None) -> dict[str, Any]:
    """Check that a prior is its selection record's winner: the record exists, is the file the prior names
    (sha256), and names the prior's ``l1_weight``, dataset and validation maps.

    :param prior: a conditional prior whose ``training_info`` names a record.
    :param root: the folder the record's name is relative to (default: the one holding the package, where
        the shipped record is package data).
    :return: the record.
    :raises ValueError: naming what does not match.
    """
    from gan_transfer.prior.checkpoint import ids_sha256

    info = prior.training_info or {}
    name = info.get("selection_record")
    if not name:
        raise ValueError("the prior names no selection record (training.selection_record)")
    path = Path(root if root is not None else _package_root()) / name
    if not path.is_file():
        raise ValueError(f"the prior's selection record {name} does not exist under {path.parent}")
    if _sha256_file(path) != info.get("selection_record_sha256"):
        raise ValueError(f"the selection record {path} is not the file the prior names (sha256 differs)")
    rec = read_record(path)
    checks = {
        "l1_weight": (float(rec["winner"].get("l1_weight", math.nan)), float(prior.l1_weight)),
        "data_sha256": (rec["dataset"].get("data_sha256"), (prior.dataset_info or {}).get("data_sha256")),
        "val_ids_sha256": (rec["dataset"].get("val_ids_sha256"), ids_sha256(prior.val_map_ids)),
    }
    wrong = [k for k, (a, b) in checks.items() if a != b]
    if wrong:
        raise ValueError(f"the prior is not the winner of its selection record {name}: {wrong} differ")
    return rec


def format_record(rec: Mapping[str, Any]) -> str:
    """The record's settings as a text table (mean regret and final success with 95 % intervals), winner marked."""
    def cell(iv: Mapping[str, float], spec: str) -> str:
        return f"{iv['mean']:{spec}} [{iv['low']:{spec}}, {iv['high']:{spec}}]"

    width = max(len("setting"), *(len(s["name"]) for s in rec["settings"]))
    lines = [f"{'setting':<{width}}  {'regret [95 % CI]':<26}{'final success [95 % CI]':<29}regret - winner [95 % CI]"]
    for s in rec["settings"]:
        mark = (" *" if s["name"] == rec["winner"]["name"] else "") + (" (shipped)" if s["shipped"] else "")
        lines.append(f"{s['name']:<{width}}  {cell(s['regret'], '.3f'):<26}{cell(s['final_success'], '.4f'):<29}"
                     f"{cell(s['regret_minus_winner'], '+.3f')}{mark}")
    return "\n".join(lines)
