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
- ``train-family-prior`` (:func:`check_training_size`, every count at its worst case, so that the bound holds before
  anything is drawn): a mask is stored as one ``uint8`` code and one ``int8`` target per cell, its network input
  (one-hot planes, 20 B per cell) built per batch of 128, so a stored mask costs :data:`MASK_BYTES_STORED` 2 B per
  cell (twice for the training masks when the refinement's states join them in a new tensor), and the set being
  built :data:`MASK_BYTES_BUILD` 8 B per cell more (its pieces, their concatenation, the transposed copies, the
  true layouts, the targets' temporaries); the explorers' masks are simulated as the dataset's are
  (:data:`MASK_BYTES_PER_CELL`, :data:`LAYOUT_BYTES_PER_ENTRY`); a planner run (``--planner-runs``,
  ``--refine-runs``, ``--validation-runs``) is a lockstep run (:data:`RUN_BYTES_PER_ENTRY`) whose planner may query
  the belief network for every run at once, :data:`VALIDATION_BYTES_PER_CELL_WIDTH` 16 B per cell and unit of width
  (measured 14.5 B); a planner run keeps at most one knowledge state per cell it learns plus its start
  (``side x side + 1``: a state is kept only when its knowledge changed), the count the worst case takes; the
  validation masks go through the network in chunks of at most :data:`VALIDATION_CHUNK_BYTES` of activations, their
  logits kept for the loss (4 B per cell and class, three copies in the loss: 12 B).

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
#: a stored mask's bytes per cell (code and target), the set being built's extra bytes per cell; a belief query's
#: bytes per cell and unit of network width (a validation chunk's, a planner's query)
MASK_BYTES_STORED, MASK_BYTES_BUILD, VALIDATION_BYTES_PER_CELL_WIDTH = 2, 8, 16
#: the most bytes of activations one validation chunk takes through the widest network (the shipped priors' whole
#: validation sets fit in one chunk, so their log-losses are those of one batch, as they were trained)
VALIDATION_CHUNK_BYTES = 256 << 20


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


def validation_chunk(cells: int, width: int) -> int:
    """The most validation masks of ``cells`` cells that go through a network of ``width`` at once
    (:data:`VALIDATION_CHUNK_BYTES`)."""
    return max(1, VALIDATION_CHUNK_BYTES // (int(cells) * VALIDATION_BYTES_PER_CELL_WIDTH * max(1, int(width))))


def training_bytes(cells: int, train_masks: int, validation_masks: int, width: int, n_classes: int = 4,
                   refine_masks: int = 0) -> int:
    """The masks' part of :func:`check_training_size` for known mask counts (also checked once the planners' states,
    whose number is known only after they ran, joined the masks): the stored masks, the largest set's build, one
    validation chunk through the widest network, and the validation logits (module docs).

    :param refine_masks: the refinement's states, joined to the training masks in new tensors.
    """
    stored = train_masks * (2 if refine_masks else 1) + 2 * refine_masks + validation_masks
    build = max(train_masks, validation_masks, refine_masks)
    chunk = min(int(validation_masks), validation_chunk(cells, width))
    return cells * (stored * MASK_BYTES_STORED + build * MASK_BYTES_BUILD
                    + chunk * VALIDATION_BYTES_PER_CELL_WIDTH * int(width) + validation_masks * 12 * int(n_classes))


def check_training_masks(cells: int, train_masks: int, validation_masks: int, width: int, what: str,
                         n_classes: int = 4, refine_masks: int = 0) -> int:
    """A layout prior's masks, bounded by their memory.

    :raises ValueError: naming ``what`` (the flags), the estimate and the bound.
    """
    estimate = training_bytes(cells, train_masks, validation_masks, width, n_classes, refine_masks)
    if estimate > MEMORY_BUDGET:
        raise ValueError(f"{what}: {train_masks:,} training and {validation_masks:,} validation masks of {cells} "
                         f"cells at width {width} take about {_gib(estimate)}; at most {_gib(MEMORY_BUDGET)} (memory)")
    return estimate


def check_training_size(family: TaskFamily, sizes: tuple[int, ...], n_train: int, n_validation: int,
                        masks_per_layout: int, widths: tuple[int, ...], transpose: bool, planner_runs: int = 0,
                        refine_runs: int = 0, validation_runs: int = 0) -> int:
    """``train-family-prior``'s masks (the explorers', the planners' at their most states, the refinement's),
    training and validation, and its planner runs, bounded by their memory before any work (layouts counted as the
    family holds at most: :func:`gan_transfer.families.layout_bounds.max_layouts`; module docs).

    :param validation_runs: planner runs per validation layout of the planning regret (0: selection by log-loss).
    :return: the estimate in bytes (the masks summed over sizes, the largest set's simulation or planner runs on
        top: they run one at a time, and their arrays go when they end).
    """
    from gan_transfer.families.layout_bounds import max_layouts

    width, n_codes = max(widths), max(2, len(family.knowledge_codes))
    stored, transient = 0, 0
    for s in sizes:
        bound = max_layouts(family, s)
        train = min(n_train, bound) if bound is not None else n_train
        val = min(n_validation, bound) if bound is not None else n_validation
        cells, double = s * s, 2 if transpose else 1
        states = cells + 1  # a planner run keeps at most one state per cell it learns, and its start
        train_masks = double * train * (masks_per_layout + states * planner_runs)
        val_masks = val * (masks_per_layout + states * planner_runs)
        stored += training_bytes(cells, train_masks, val_masks, width, n_codes - 1, double * train * states *
                                 refine_runs)
        simulated = max(train, val) * (masks_per_layout * cells * MASK_BYTES_PER_CELL
                                       + model_entries(family, s) * LAYOUT_BYTES_PER_ENTRY)
        runs = max(train * planner_runs, val * planner_runs, train * refine_runs, val * validation_runs)
        planners = runs * (RUN_BYTES_PER_ENTRY * model_entries(family, s) + RUN_BYTES_FIXED
                           + cells * VALIDATION_BYTES_PER_CELL_WIDTH * width)
        transient = max(transient, simulated, planners)
    total = stored + transient
    if total > MEMORY_BUDGET:
        raise ValueError(f"--n-train {n_train:,} / --n-validation {n_validation:,} x (--masks-per-layout "
                         f"{masks_per_layout:,} + side x side + 1 states x (--planner-runs {planner_runs} + "
                         f"--refine-runs {refine_runs})) at --widths up to {width} on sizes {list(sizes)}: about "
                         f"{_gib(total)} at the worst case (masks {_gib(stored)}, the largest simulation or planner "
                         f"runs {_gib(transient)}); at most {_gib(MEMORY_BUDGET)} (memory: {MASK_BYTES_STORED} B per "
                         f"mask cell, a planner run keeps at most one state per cell plus its start)")
    return total
