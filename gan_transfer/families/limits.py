"""The memory bounds of the families commands, checked before any work (no torch, no numba: the CLI calls them first).

Each bound is a byte estimate from the sizes a command accepts, with the cost per unit measured (on
SimpleCrossingS9N3 / LavaCrossingS9N2 / FrozenLake 8x8, peak resident memory over the process's own before the
work, ``/proc/self/status`` VmHWM) and rounded up; the estimate must stay under :data:`MEMORY_BUDGET`, which leaves
room for the interpreter, numpy, numba and torch (about 0.5 GB) within the 2 GiB every accepted input must stay
under:

- ``benchmark --preset families``: a job (one row, one seed) runs its ``layouts`` runs at once in the lockstep
  engine; a run holds its Q table, its layout's sparse model, its knowledge and planner state and its evaluation
  curve: measured 48 B per (state, action, outcome) for the learning rows, up to 146 B for the 32-draw posterior
  planner (its draws' marginals), so :data:`RUN_BYTES_PER_ENTRY` 160 B plus :data:`RUN_BYTES_FIXED` 16 kB per run.
  The bound is per process: each worker of the process pool runs one job at a time and holds its own interpreter,
  libraries and priors (:data:`PROCESS_BYTES`), so the workers that run at once must fit the machine's memory
  together (:func:`machine_memory`), the parent process included;
- ``dataset --family``: a simulated knowledge mask costs about 36 B per cell while it is simulated (its codes, its
  tracker, the step's temporaries; :data:`MASK_BYTES_PER_CELL` 40 B), a layout its Q* and model, 57 B per
  (state, action, outcome) (:data:`LAYOUT_BYTES_PER_ENTRY` 96 B);
- ``train-family-prior``: a training mask holds its codes, truth, one-hot planes and targets, 116 B per cell
  (:data:`TRAIN_BYTES_PER_CELL` 128 B); a validation mask is also pushed through the network in one batch for its
  log-loss, 14.5 B per cell per unit of the widest candidate width on top
  (:data:`VALIDATION_BYTES_PER_CELL_WIDTH` 16 B).

Every error is a ``ValueError`` naming the flags, the estimate and the bound.
"""

from __future__ import annotations

from gan_transfer.families.base import TaskFamily

#: the most bytes a command's sized arrays may take by the estimates below (2 GiB minus the interpreter's share)
MEMORY_BUDGET = 1_342_177_280  # 1.25 GiB
#: a lockstep run's bytes per (state, action, outcome) of its layout's model, and per run
RUN_BYTES_PER_ENTRY, RUN_BYTES_FIXED = 160, 16_384
#: what every process takes besides its sized arrays (the interpreter, numpy, numba, torch, its priors): the 2 GiB
#: bound less :data:`MEMORY_BUDGET`
PROCESS_BYTES = 2**31 - MEMORY_BUDGET
#: a simulated knowledge mask's bytes per cell, and a dataset layout's per (state, action, outcome)
MASK_BYTES_PER_CELL, LAYOUT_BYTES_PER_ENTRY = 40, 96
#: a training mask's bytes per cell; a validation mask's extra bytes per cell and unit of network width
TRAIN_BYTES_PER_CELL, VALIDATION_BYTES_PER_CELL_WIDTH = 128, 16


def _gib(n: float) -> str:
    return f"{n / 2**30:.2f} GiB"


def model_entries(family: TaskFamily, size: int) -> int:
    """``states x actions x outcomes`` of one layout's model at a size (outcomes: 3 for a slippery FrozenLake-like
    family, read from the family's ``is_slippery``; 1 otherwise, as MiniGrid's deterministic moves)."""
    outcomes = 3 if getattr(family, "is_slippery", False) else 1
    return family.n_states(size) * family.n_actions * outcomes


def machine_memory() -> int | None:
    """This machine's physical memory in bytes (``None`` where the system does not say)."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def check_benchmark_runs(family: TaskFamily, size: int, n_layouts: int, workers: int = 1, flags: str = "--n-maps"
                         ) -> int:
    """The families benchmark's runs of one job (one row, one seed: ``n_layouts`` runs at once) bounded by their
    memory in each process, and ``workers`` such processes at once bounded by the machine's memory.

    :param workers: the processes that run jobs at once (1: this process only).
    :param flags: the flags that set ``n_layouts``, for the error.
    :return: the estimate in bytes, every process together.
    :raises ValueError: a job over :data:`MEMORY_BUDGET` (naming ``flags``), or workers over the machine's memory
        (naming ``--workers`` and how many fit).
    """
    per_run = RUN_BYTES_PER_ENTRY * model_entries(family, size) + RUN_BYTES_FIXED
    job = int(n_layouts) * per_run
    if job > MEMORY_BUDGET:
        raise ValueError(f"{flags}: {n_layouts:,} layouts of task family {family.name!r} at {size}x{size} make "
                         f"{n_layouts:,} runs of one row and seed at once, about {_gib(job)} "
                         f"({per_run / 1024:.0f} KiB a run); at most {MEMORY_BUDGET // per_run:,} runs fit the "
                         f"{_gib(MEMORY_BUDGET)} bound of a process")
    workers = max(1, int(workers))
    # the parent holds no runs while a pool works, but its interpreter and priors all the same
    total = workers * (job + PROCESS_BYTES) + (PROCESS_BYTES if workers > 1 else 0)
    memory = machine_memory()
    if memory is not None and total > memory:
        fit = max(1, (memory - PROCESS_BYTES) // (job + PROCESS_BYTES))
        raise ValueError(f"--workers: {workers:,} processes running {n_layouts:,} runs of task family "
                         f"{family.name!r} at {size}x{size} each take about {_gib(total)} together (each "
                         f"{_gib(job + PROCESS_BYTES)} with its interpreter and priors); this machine has "
                         f"{_gib(memory)}: at most {fit:,} workers fit")
    return total


def check_dataset_size(family: TaskFamily, size: int, n_layouts: int, masks_per_layout: int) -> int:
    """A family dataset's layouts and knowledge masks, bounded by their memory.

    :return: the estimate in bytes.
    :raises ValueError: naming ``--n-layouts`` and ``--masks-per-layout``.
    """
    masks = int(n_layouts) * int(masks_per_layout)
    estimate = masks * size * size * MASK_BYTES_PER_CELL + int(n_layouts) * model_entries(family, size) * \
        LAYOUT_BYTES_PER_ENTRY
    if estimate > MEMORY_BUDGET:
        raise ValueError(f"--n-layouts {n_layouts:,} x --masks-per-layout {masks_per_layout:,} of task family "
                         f"{family.name!r} at {size}x{size}: {masks:,} knowledge masks and {n_layouts:,} layouts' "
                         f"tables, about {_gib(estimate)}; at most {_gib(MEMORY_BUDGET)} (memory)")
    return estimate


def training_bytes(cells: int, train_masks: int, validation_masks: int, width: int) -> int:
    """The estimate of :func:`check_training_size` for known mask counts (also checked once the planners' states,
    whose number is known only after they ran, joined the masks)."""
    return cells * (train_masks * TRAIN_BYTES_PER_CELL
                    + validation_masks * (TRAIN_BYTES_PER_CELL + VALIDATION_BYTES_PER_CELL_WIDTH * int(width)))


def check_training_masks(cells: int, train_masks: int, validation_masks: int, width: int, what: str) -> int:
    """A layout prior's masks, bounded by their memory.

    :raises ValueError: naming ``what`` (the flags), the estimate and the bound.
    """
    estimate = training_bytes(cells, train_masks, validation_masks, width)
    if estimate > MEMORY_BUDGET:
        raise ValueError(f"{what}: {train_masks:,} training and {validation_masks:,} validation masks of {cells} "
                         f"cells at width {width} take about {_gib(estimate)}; at most {_gib(MEMORY_BUDGET)} "
                         "(memory: every validation mask goes through the network at once)")
    return estimate


def check_training_size(family: TaskFamily, sizes: tuple[int, ...], n_train: int, n_validation: int,
                        masks_per_layout: int, widths: tuple[int, ...], transpose: bool) -> int:
    """``train-family-prior``'s explorers' masks, training and validation, bounded by their memory before any
    work (layouts counted as the family holds at most: :func:`gan_transfer.families.layout_bounds.max_layouts`).

    :return: the estimate in bytes (summed over sizes).
    """
    from gan_transfer.families.layout_bounds import max_layouts

    total = 0
    for s in sizes:
        bound = max_layouts(family, s)
        train = min(n_train, bound) if bound is not None else n_train
        val = min(n_validation, bound) if bound is not None else n_validation
        total += training_bytes(s * s, train * masks_per_layout * (2 if transpose else 1), val * masks_per_layout,
                                max(widths))
    if total > MEMORY_BUDGET:
        raise ValueError(f"--n-train {n_train:,} / --n-validation {n_validation:,} x --masks-per-layout "
                         f"{masks_per_layout:,} at --widths up to {max(widths)} on sizes {list(sizes)}: about "
                         f"{_gib(total)} of masks; at most {_gib(MEMORY_BUDGET)} (memory: every validation mask goes "
                         "through the widest network at once, 16 B per cell and unit of width)")
    return total
