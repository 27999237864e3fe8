"""What the benchmark runs: one spec type for every row, the registry of rows, the report's groups, the presets.

Every method is a :class:`MethodSpec`: the thesis's (vanilla, L2 pull, discriminator gradient, global
search, hybrid), the controls (tuned vanilla, untrained discriminator, uniform tables), the Gaussian
mixture's rows, the conditional prior's rows and the model-based yardstick. A row names the *prior
slot* it uses (``"gan"``, ``"mixture"``, ``"conditional"``, or the name of an extra prior), so one run
can mix rows of several priors; the runner (:mod:`gan_transfer.benchmark.runner`) fills the slots and
records each row's prior by its content hash. Settings come from :mod:`gan_transfer.presets`. The
report (:mod:`gan_transfer.benchmark.report`) builds its panels and tables from these specs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from types import MappingProxyType
from typing import Any

from gan_transfer import presets
from gan_transfer.benchmark.tuned import FAMILIES as TUNED_FAMILIES
from gan_transfer.updates import EXPLORATIONS, PRIOR_UPDATES

KINDS = ("learn", "search", "model_based")
#: the Q-learning (or acting) settings a row can use: a table of :mod:`gan_transfer.presets` each
Q_SETTINGS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {"thesis": presets.THESIS_Q, "tuned": presets.TUNED_Q, "model_based": presets.MODEL_BASED})
#: ``q="sized"``: the settings tuned for the run's map size and budget on validation maps
#: (:func:`gan_transfer.benchmark.tuned.tuned_settings` of the row's ``tuned_family``), resolved at run time
SIZED = "sized"
#: the settings a row's ``q_overrides`` may set, over its ``q`` table (``q_init_value``: every entry starts
#: there, the optimistic start; ``ucb_bonus``: the bonus scale of ``exploration="ucb"``)
Q_OVERRIDE_KEYS = ("learning_rate", "gamma", "exploration_initial_eps", "exploration_final_eps",
                   "exploration_fraction", "failure_penalty", "q_init_value", "ucb_bonus")
#: what a yardstick plans on: the discovered map (unknown = frozen) or a posterior draw of the task family (PSRL)
PLANNERS = ("discovered", "posterior")
TERMS = ("l2", "grad")
SOURCES = ("prior", "uniform")
SCORINGS = ("rollout", "exact")
#: the prior slots of the built-in rows: which argument of ``run_benchmark`` fills each (``conditional``: the
#: 4x4-only experience-conditioned prior of the ``cond_pull`` family; ``any_size``: the any-size one of ``cond_any``)
PRIOR_SLOTS: Mapping[str, str] = MappingProxyType(
    {"gan": "prior", "mixture": "mixture_prior", "conditional": "conditional_prior", "any_size": "any_size_prior"})
#: the slot a row's configuration hash names: the any-size slot was the ``conditional`` slot when its first results
#: were published, so it hashes under that name (the prior's content hash, also in the hash, tells the priors apart)
HASHED_SLOTS: Mapping[str, str] = MappingProxyType({"any_size": "conditional"})
#: every comparison of the report is against these rows, when they ran (the first is the reference)
REFERENCES = ("vanilla", "vanilla_tuned", "vanilla_sized")


@dataclass(frozen=True)
class MethodSpec:
    """One row of the benchmark.

    :param name: file-safe key.
    :param label: human-readable name for tables and plots.
    :param kind: ``"learn"`` (lockstep Q-learning, optionally from a searched table), ``"search"``
        (best of N tables) or ``"model_based"`` (the yardstick: plans on the discovered map).
    :param q: the settings of :data:`Q_SETTINGS`: ``"thesis"``, ``"tuned"`` or ``"model_based"``; or
        ``"sized"`` (:data:`SIZED`): tuned for the run's size and budget, of the family ``tuned_family``.
    :param td: learn by TD (``False``: the table is the latest proposal, or the plan).
    :param prior: the prior slot the row uses (``None``: none).
    :param term: ``None``, ``"l2"`` (pull toward the prior's mean table) or ``"grad"`` (the prior's own
        gradient: the discriminator's, the mixture's, or the conditional discriminator's under the
        knowledge of the latest query).
    :param mode: the term's ``whole`` / ``pair`` / ``row``.
    :param beta: the term's step size.
    :param warmup: episodes per run before the term starts.
    :param discriminator: ``"trained"`` or ``"untrained"`` (control: fresh random weights).
    :param refresh_every: gradient recomputed every this many steps.
    :param max_step: bound on each entry of a term's step (``None``: unbounded, the thesis).
    :param source: tables searched: ``"prior"`` (the row's prior's samples) or ``"uniform"`` (control);
        ``None`` for none.
    :param scoring: ``"rollout"`` (episodes counted in the timesteps) or ``"exact"`` (the known model,
        not counted: the thesis's accounting).
    :param proposal: the conditional prior's proposal: queried under the run's knowledge, re-queried
        every ``requery_every`` episodes (the best of ``requery_samples``), the table started from it
        (``proposal_init``) and pulled toward it (``proposal_beta``, ``proposal_mode``).
    :param requery_every: episodes between two queries.
    :param requery_samples: generated tables per query.
    :param proposal_beta: step of the pull toward the proposal (0: off).
    :param proposal_mode: the pull's ``whole`` / ``pair`` / ``row``.
    :param proposal_init: start the table from the first proposal.
    :param requery_on_change: skip a due query when the run has learnt nothing new since its last one.
    :param exploration: ``"epsilon"`` (epsilon-greedy) or ``"ucb"`` (UCB Q-learning:
        :mod:`gan_transfer.engine.exploration`; greedy, count-based step and bonus ``ucb_bonus``, tables
        started at ``q_init_value``).
    :param q_overrides: ``((key, value), ...)`` of :data:`Q_OVERRIDE_KEYS` merged over the ``q`` table.
    :param tuned_family: with ``q="sized"``, the tuned baseline's family (:data:`TUNED_FAMILIES`).
    :param planner: a ``model_based`` row's plan (:data:`PLANNERS`): ``"discovered"`` (the discovered map) or
        ``"posterior"`` (PSRL with the task family as prior, :mod:`gan_transfer.engine.posterior_sampling`).
    :param group: the report's panel (a key of :data:`GROUPS`).
    :param control: a control rather than a method.
    :param yardstick: a yardstick (uses what no learner has), not a competitor.
    :param thesis: the thesis's row this reproduces (a key of the report's ``THESIS_AUC``), if any.
    :param versus: the row this one is a control of, or an alternative to (the report pairs them).
    :param beats: ``((other row, claim), ...)``: the report tests that this row's AuC is above the other's.
    :param short: a short name for legends (global search's plot).
    :param tuned_record: with ``q="sized"``, the tuned-baselines record its settings are read from (``None``: the
        shipped one, :data:`gan_transfer.benchmark.tuned.RECORD`); the settings it resolves to, not the path, key
        the configuration hash.
    """

    name: str
    label: str
    kind: str = "learn"
    q: str = "thesis"
    td: bool = True
    prior: str | None = None
    term: str | None = None
    mode: str = "pair"
    beta: float = 0.5
    warmup: int = 0
    discriminator: str = "trained"
    refresh_every: int = 1
    max_step: float | None = None
    source: str | None = None
    scoring: str = "rollout"
    proposal: bool = False
    requery_every: int = presets.CONDITIONAL["requery_every"]
    requery_samples: int = presets.CONDITIONAL["requery_samples"]
    proposal_beta: float = 0.0
    proposal_mode: str = presets.CONDITIONAL["proposal_mode"]
    proposal_init: bool = presets.CONDITIONAL["proposal_init"]
    requery_on_change: bool = False
    exploration: str = "epsilon"
    q_overrides: tuple[tuple[str, Any], ...] = ()
    tuned_family: str | None = None
    planner: str = "discovered"
    group: str = "baselines"
    control: bool = False
    yardstick: bool = False
    thesis: str | None = None
    versus: str | None = None
    beats: tuple[tuple[str, str], ...] = ()
    short: str = ""
    tuned_record: str | None = None

    def __post_init__(self) -> None:
        _check_spec(self)

    @property
    def uses_prior(self) -> bool:
        """Whether the row needs its prior slot filled."""
        return self.prior is not None


def _check_spec(spec: MethodSpec) -> None:
    def choice(field: str, allowed: Iterable[Any]) -> None:
        if getattr(spec, field) not in tuple(allowed):
            raise ValueError(f"method {spec.name!r}: {field} is {getattr(spec, field)!r}; expected one of "
                             f"{tuple(allowed)}")

    if not spec.name or not spec.name.replace("_", "").isalnum():
        raise ValueError(f"method name {spec.name!r} must be letters, digits and underscores (it names files)")
    choice("kind", KINDS)
    choice("q", (*Q_SETTINGS, SIZED))
    choice("exploration", EXPLORATIONS)
    choice("planner", PLANNERS)
    choice("tuned_family", (None, *TUNED_FAMILIES))
    choice("term", (None, *TERMS))
    choice("source", (None, *SOURCES))
    choice("scoring", SCORINGS)
    choice("discriminator", ("trained", "untrained"))
    choice("mode", PRIOR_UPDATES)
    choice("proposal_mode", PRIOR_UPDATES)
    choice("group", GROUPS)
    for name in ("refresh_every", "requery_every", "requery_samples"):
        if int(getattr(spec, name)) < 1:
            raise ValueError(f"method {spec.name!r}: {name} must be at least 1")
    if spec.warmup < 0 or spec.beta < 0 or spec.proposal_beta < 0:
        raise ValueError(f"method {spec.name!r}: warmup, beta and proposal_beta must be >= 0")
    needs_prior = spec.term is not None or spec.proposal or spec.source == "prior"
    if needs_prior != (spec.prior is not None):
        raise ValueError(f"method {spec.name!r}: a prior slot is needed exactly when a term, a proposal or a "
                         "search of the prior's samples is")
    if spec.kind == "search" and (spec.source is None or spec.term or spec.proposal):
        raise ValueError(f"method {spec.name!r}: a search row searches a source and has no term or proposal")
    if spec.kind == "model_based" and (spec.td or spec.prior is not None):
        raise ValueError(f"method {spec.name!r}: the model-based yardstick learns no TD and uses no prior")
    if not spec.td and spec.kind == "learn" and not spec.proposal:
        raise ValueError(f"method {spec.name!r}: without TD, a learning row's table must be its proposal")
    _check_q_choice(spec)


def _check_q_choice(spec: MethodSpec) -> None:
    """The settings side of a row: tuned family, overrides, exploration, planner."""
    if spec.tuned_record is not None and spec.q != SIZED:
        raise ValueError(f"method {spec.name!r}: a tuned_record is read only by a q={SIZED!r} row")
    if (spec.q == SIZED) != (spec.tuned_family is not None):
        raise ValueError(f"method {spec.name!r}: q={SIZED!r} needs a tuned_family (one of {TUNED_FAMILIES}), and "
                         "only it does")
    keys = [k for k, _ in spec.q_overrides]
    if any(not isinstance(pair, tuple) or len(pair) != 2 for pair in spec.q_overrides) or len(set(keys)) != len(keys):
        raise ValueError(f"method {spec.name!r}: q_overrides must be distinct (key, value) pairs")
    unknown = sorted(set(keys) - set(Q_OVERRIDE_KEYS))
    if unknown:
        raise ValueError(f"method {spec.name!r}: q_overrides keys {unknown}; expected among {Q_OVERRIDE_KEYS}")
    if spec.exploration == "ucb" and (spec.kind != "learn" or not spec.td or spec.source is not None or spec.proposal):
        raise ValueError(f"method {spec.name!r}: UCB exploration is a TD rule from its own optimistic start (a "
                         "learning row with TD, no searched start, no proposal)")
    if spec.planner != "discovered" and spec.kind != "model_based":
        raise ValueError(f"method {spec.name!r}: a planner is a model_based row's")


def q_settings(spec: MethodSpec, size: int | None = None, timesteps: int | None = None) -> dict[str, Any]:
    """A row's Q-learning (or acting) settings: its ``q`` table (tuned for the size and budget with
    ``q="sized"``), its ``q_overrides`` merged over it.

    :param spec: the row.
    :param size: the map side (needed with ``q="sized"``).
    :param timesteps: the budget of every run (needed with ``q="sized"``).
    :return: a fresh dict.
    :raises ValueError: a sized row without size and budget, or one the tuned record does not cover.
    """
    if spec.q != SIZED:
        settings = dict(Q_SETTINGS[spec.q])
    else:
        if size is None or timesteps is None:
            raise ValueError(f"method {spec.name!r}: its settings are tuned per map size and budget; give both")
        from gan_transfer.benchmark.tuned import tuned_settings

        record = () if spec.tuned_record is None else (spec.tuned_record,)  # None: the shipped record
        settings = {**presets.TUNED_Q, **tuned_settings(spec.tuned_family, int(size), int(timesteps), *record)}
    settings.update(dict(spec.q_overrides))
    return settings


#: the report's panels: a title each; ``intro`` is the paragraph of a group's paired comparisons
GROUPS: Mapping[str, Mapping[str, str]] = MappingProxyType({
    "baselines": {"title": "baselines: vanilla, tuned vanilla, L2 toward the mean table"},
    "discriminator": {"title": "discriminator gradient (trained prior)"},
    "controls": {"title": "controls: untrained discriminator"},
    "search": {"title": "generator: global search and hybrid"},
    "mixture": {
        "title": "Gaussian-mixture prior (non-adversarial baseline)",
        "intro": "The same updates and searches with a Gaussian mixture over Q-tables in place of the GAN (its score "
                 "`sigmoid((log p - c) / T)`, loss `(1 - score)^2`, the discriminator's betas and warm-ups). A GAN "
                 "claim holds only where the GAN row beats the mixture row; paired differences GAN - mixture, 95 % "
                 "intervals.",
    },
    "conditional": {"title": "experience-conditioned prior and the model-based yardstick"},
    "any_size": {"title": "the any-size experience-conditioned prior"},
    "prior_free": {
        "title": "prior-free baselines (tuned for each size and budget) and the task family's PSRL",
        "intro": "What a user would pick instead of transfer: Q-learning, optimistic initial values and UCB "
                 "Q-learning, each tuned on validation maps for this map size and budget "
                 "(gan_transfer.benchmark.tuned); and posterior sampling whose prior is the task family itself (a "
                 "yardstick: a near-perfect model of how the maps are drawn). Paired differences, 95 % intervals.",
    },
})


def _thesis_rows() -> list[MethodSpec]:
    beta, warm, l2 = presets.THESIS_PRIOR_BETA, presets.THESIS_PRIOR_WARMUP, presets.THESIS_L2_BETA
    s = [MethodSpec("vanilla", "vanilla Q-learning (thesis settings)", thesis="vanilla"),
         MethodSpec("vanilla_tuned", "vanilla Q-learning, tuned (QLearning defaults)", q="tuned", control=True)]
    for mode in ("whole", "pair", "row"):
        s.append(MethodSpec(f"l2_{mode}", f"L2 toward mean table, {mode}", prior="gan", term="l2", mode=mode,
                            beta=l2))
    for mode in ("whole", "pair", "row"):
        s.append(MethodSpec(f"disc_{mode}", f"discriminator gradient, {mode}", prior="gan", term="grad", mode=mode,
                            beta=beta[mode], warmup=warm[mode], thesis=mode, group="discriminator",
                            beats=(("l2_pair", "The discriminator (pair) beats the L2 pull toward the mean (pair) on "
                                    "AuC"),) if mode == "pair" else ()))
        s.append(MethodSpec(f"disc_{mode}_untrained", f"discriminator gradient, {mode}, untrained D", prior="gan",
                            term="grad", mode=mode, beta=beta[mode], warmup=warm[mode], discriminator="untrained",
                            control=True, group="controls", versus=f"disc_{mode}"))
    s.append(MethodSpec("disc_pair_bounded", "discriminator gradient, pair, step bounded at "
                        f"{presets.BOUNDED_PRIOR_STEP} (GANQLearning default)", prior="gan", term="grad",
                        beta=beta["pair"], warmup=warm["pair"], max_step=presets.BOUNDED_PRIOR_STEP,
                        group="discriminator"))
    s.append(MethodSpec("disc_pair_k10", "discriminator gradient, pair, refreshed every 10 steps", prior="gan",
                        term="grad", beta=beta["pair"], warmup=warm["pair"], refresh_every=10, group="discriminator",
                        versus="disc_pair"))
    s.append(MethodSpec("search_gan", "global search, generated tables", kind="search", prior="gan", source="prior",
                        group="search", thesis="search", short="generated"))
    s.append(MethodSpec("search_uniform", "global search, uniform random tables", kind="search", source="uniform",
                        control=True, group="search", versus="search_gan", short="uniform random"))
    for source, ctrl, tag in (("prior", False, ""), ("uniform", True, "_uniform")):
        what = "generated" if source == "prior" else "uniform random"
        s.append(MethodSpec(f"hybrid{tag}", f"hybrid: best {what} table (rollouts counted), then pair", prior="gan",
                            term="grad", beta=beta["pair"], warmup=warm["pair"], source=source, scoring="rollout",
                            control=ctrl, thesis=None if ctrl else "hybrid", group="search",
                            versus="hybrid" if ctrl else None))
        s.append(MethodSpec(
            f"hybrid_exact{tag}", f"hybrid: best {what} table (exact, not counted), then pair", prior="gan",
            term="grad", beta=beta["pair"], warmup=warm["pair"], source=source, scoring="exact", control=ctrl,
            thesis=None if ctrl else "hybrid", group="search", versus="hybrid_exact" if ctrl else None,
            beats=() if ctrl else (("disc_pair", "Hybrid's AuC above pair's (thesis 2028.64 vs 1816.29)"),)))
    return s


def _mixture_rows() -> list[MethodSpec]:
    """The Gaussian-mixture prior's rows: its gradient with the discriminator's step sizes and warm-ups,
    global search on its samples, and the exact hybrid (each paired with its GAN row)."""
    beta, warm = presets.THESIS_PRIOR_BETA, presets.THESIS_PRIOR_WARMUP
    s = [MethodSpec(f"mix_{mode}", f"mixture prior gradient, {mode}", prior="mixture", term="grad", mode=mode,
                    beta=beta[mode], warmup=warm[mode], group="mixture", versus=f"disc_{mode}")
         for mode in ("whole", "pair", "row")]
    s.append(MethodSpec("search_mixture", "global search, mixture samples", kind="search", prior="mixture",
                        source="prior", group="mixture", versus="search_gan", short="mixture samples"))
    s.append(MethodSpec("hybrid_exact_mixture", "hybrid: best mixture sample (exact, not counted), then mixture pair",
                        prior="mixture", term="grad", beta=beta["pair"], warmup=warm["pair"], source="prior",
                        scoring="exact", group="mixture", versus="hybrid_exact"))
    return s


def _conditional_rows() -> list[MethodSpec]:
    """The experience-conditioned prior's rows (tuned Q-learning) and the model-based yardstick."""
    cond, grad = presets.CONDITIONAL, presets.CONDITIONAL_GRAD
    any_size, any_q = presets.CONDITIONAL_ANY_SIZE, presets.CONDITIONAL_ANY_SIZE_Q
    pull = {"prior": "conditional", "q": "tuned", "proposal": True, "group": "conditional"}
    term = {"term": "grad", "mode": grad["prior_update"], "beta": grad["prior_beta"],
            "max_step": grad["prior_max_step"]}
    pull_text = f"pull toward the proposal ({cond['proposal_mode']}, {cond['proposal_beta']})"
    grad_text = (f"conditional discriminator gradient ({grad['prior_update']}, {grad['prior_beta']}, bounded "
                 f"{grad['prior_max_step']})")
    return [
        MethodSpec("model_based", "MODEL-BASED yardstick: plans on the discovered map (unknown = frozen), replans on "
                   f"each hole, epsilon {presets.MODEL_BASED['exploration_initial_eps']}", kind="model_based",
                   q="model_based", td=False, yardstick=True, group="conditional"),
        MethodSpec("cond_proposal", "conditional prior only: the table is the latest proposal (no TD)", td=False,
                   **pull),
        MethodSpec("cond_pull", f"conditional prior: tuned Q-learning + {pull_text}",
                   proposal_beta=cond["proposal_beta"], **pull),
        MethodSpec("cond_grad", f"conditional prior: tuned Q-learning from the proposal + {grad_text}", **pull,
                   **term),
        MethodSpec("cond_pull_grad", f"conditional prior: {pull_text} + {grad_text}",
                   proposal_beta=cond["proposal_beta"], **pull, **term),
        MethodSpec("cond_any", "any-size conditional prior: tuned Q-learning at epsilon "
                   f"{any_q['exploration_initial_eps']} from the proposal + pull toward it "
                   f"({any_size['proposal_mode']}, {any_size['proposal_beta']}), re-queried after new knowledge",
                   prior="any_size", q="tuned", proposal=True, group="any_size", q_overrides=tuple(any_q.items()),
                   proposal_beta=any_size["proposal_beta"], proposal_mode=any_size["proposal_mode"],
                   proposal_init=any_size["proposal_init"], requery_every=any_size["requery_every"],
                   requery_samples=any_size["requery_samples"], requery_on_change=any_size["requery_on_change"]),
    ]


#: the task family's frozen-tile probability PSRL's prior uses: the generator's (the env's ``p`` default)
PSRL_FROZEN_PROBABILITY = 0.8


def _prior_free_rows() -> list[MethodSpec]:
    """The baselines a user would pick instead of transfer, tuned per size and budget, and PSRL with the
    task family's prior (epsilon and discount of the model-based yardstick, so the two plans compare)."""
    sized = {"q": SIZED, "group": "prior_free"}
    eps = presets.MODEL_BASED["exploration_initial_eps"]
    return [
        MethodSpec("vanilla_sized", "Q-learning, epsilon-greedy, tuned for this size and budget",
                   tuned_family="vanilla", **sized),
        MethodSpec("optimistic_sized", "Q-learning from optimistic initial values, tuned for this size and budget",
                   tuned_family="optimistic", **sized),
        MethodSpec("ucb_sized", "UCB Q-learning (Jin et al. 2018, discounted), bonus tuned for this size and budget",
                   tuned_family="ucb", exploration="ucb", **sized),
        MethodSpec("psrl", "PSRL yardstick: posterior sampling, the task family as prior (unknown tiles frozen "
                   f"with p {PSRL_FROZEN_PROBABILITY}, S and G connected), planned with the slip model, epsilon {eps}",
                   kind="model_based", q="model_based", td=False, planner="posterior", yardstick=True,
                   group="prior_free", versus="model_based"),
    ]


METHOD_SPECS: Mapping[str, MethodSpec] = MappingProxyType(
    {m.name: m for m in (*_thesis_rows(), *_mixture_rows(), *_conditional_rows(), *_prior_free_rows())})
#: Rows that need the mixture prior (``mixture_prior=``): in no preset's default list.
MIXTURE_METHODS = tuple(n for n, m in METHOD_SPECS.items() if m.prior == "mixture")
#: Rows of the experience-conditioned prior and the yardstick.
CONDITIONAL_METHODS = tuple(n for n, m in METHOD_SPECS.items() if m.group == "conditional")
#: The prior-free baselines tuned per size and budget, and PSRL (the ``prior_free`` group).
PRIOR_FREE_METHODS = tuple(n for n, m in METHOD_SPECS.items() if m.group == "prior_free")
#: What the ``scale`` benchmark runs at every size (:mod:`gan_transfer.benchmark.scale` adds ``cond_pull`` with
#: the 4x4-only prior on 4x4): the prior-free baselines, PSRL, the model-based yardstick and the any-size
#: conditional prior's ``cond_any``.
SCALE_METHODS = (*PRIOR_FREE_METHODS, "model_based", "cond_any")
ALL_METHODS = tuple(METHOD_SPECS)


#: the row that ``extra_priors`` (``--extra-prior NAME=PATH``) runs again with each extra prior
EXTRA_PRIOR_ROW = "cond_pull"


def with_prior(spec: MethodSpec, slot: str) -> MethodSpec:
    """The same row with another prior, named ``<name>_<slot>`` (e.g. ``cond_pull`` with an extra prior).

    :param spec: a row that uses a prior.
    :param slot: the extra prior's name (letters, digits, underscores).
    :return: the new row.
    """
    if spec.prior is None:
        raise ValueError(f"method {spec.name!r} uses no prior; it cannot be run with another one")
    if slot in PRIOR_SLOTS or not slot or not slot.replace("_", "").isalnum():
        raise ValueError(f"extra prior name {slot!r} must be letters, digits and underscores, and not one of "
                         f"{tuple(PRIOR_SLOTS)}")
    return replace(spec, name=f"{spec.name}_{slot}", label=f"{spec.label}, prior {slot!r}", prior=slot,
                   versus=spec.name)


#: fields that say how a row is presented, not what it computes (left out of its configuration hash)
PRESENTATION_FIELDS = ("name", "label", "group", "control", "yardstick", "thesis", "versus", "beats", "short")


#: fields added after results were published: left out of the configuration hash while at their default,
#: so the earlier rows keep their hashes (and their stored results stay reusable)
LATE_FIELDS = ("requery_on_change", "exploration", "q_overrides", "tuned_family", "planner")
#: fields never in the configuration hash: what they select is (a record's path: the settings it resolves to)
UNHASHED_FIELDS = ("tuned_record",)


def spec_settings(spec: MethodSpec, presentation: bool = True, size: int | None = None,
                  timesteps: int | None = None) -> dict[str, Any]:
    """A row as plain data with its resolved settings (what config.json and the configuration hash record).

    :param spec: the row.
    :param presentation: include the fields of :data:`PRESENTATION_FIELDS`.
    :param size: the map side, to resolve a ``q="sized"`` row's settings.
    :param timesteps: the budget, likewise.
    :return: the fields, plus ``q_settings``: :func:`q_settings` (for a sized row without size and budget,
        only the family it will be tuned from).
    """
    out = {f.name: getattr(spec, f.name) for f in fields(spec)
           if presentation or f.name not in PRESENTATION_FIELDS}
    for f in fields(spec):
        if not presentation and (f.name in UNHASHED_FIELDS
                                 or (f.name in LATE_FIELDS and getattr(spec, f.name) == f.default)):
            del out[f.name]
    if not presentation and spec.prior is not None:
        out["prior"] = HASHED_SLOTS.get(spec.prior, spec.prior)
    if "beats" in out:
        out["beats"] = [list(b) for b in spec.beats]
    if "q_overrides" in out:
        out["q_overrides"] = [list(pair) for pair in spec.q_overrides]
    if spec.q == SIZED and (size is None or timesteps is None):
        out["q_settings"] = {"tuned_family": spec.tuned_family, "resolved": "per map size and budget, at run time"}
    else:
        out["q_settings"] = q_settings(spec, size, timesteps)
    return out


@dataclass(frozen=True)
class Preset:
    """A benchmark size.

    :param name: the preset's name.
    :param n_maps: test maps used (``None``: all of the split's test maps); a fixed random subset.
    :param seeds: number of seeds.
    :param timesteps: learning budget per run.
    :param eval_every: timesteps between exact evaluations.
    :param methods: method names run.
    :param search_ns: global search sample sizes reported (the thesis's table 7.2).
    :param search_episodes: rollout episodes per table when scoring by rollouts.
    :param search_exact_max: largest N for which the exact best-of-N (not counted) is also computed.
    :param hybrid_n: tables sampled by the hybrid with rollout scoring.
    :param hybrid_exact_n: tables sampled by the hybrid with exact scoring (the thesis used 10,000).
    :param n_boot: bootstrap replicates of every interval.
    :param map_size: the map side the preset is for (``None``: the prior's); the step limit follows the
        size: ``25 * size`` (:func:`gan_transfer.envs.model.default_max_steps`; 100 on 4x4, 200 on 8x8).
    :param success_at: timestep of the report's "success at t / optimum" column (``None``: none; a grid point).
    """

    name: str
    n_maps: int | None
    seeds: int
    timesteps: int
    eval_every: int
    methods: tuple[str, ...]
    search_ns: tuple[int, ...] = (1, 10, 1000, 5000, 10_000, 100_000)
    search_episodes: int = 10
    search_exact_max: int = 100_000
    hybrid_n: int = 100
    hybrid_exact_n: int = 10_000
    n_boot: int = 2000
    map_size: int | None = None
    success_at: int | None = None


def _methods(names: Sequence[str], exclude: Sequence[str] = ()) -> tuple[str, ...]:
    return tuple(n for n in names if n not in exclude)


_QUICK = ("vanilla", "vanilla_tuned", "l2_pair", "disc_pair", "disc_pair_untrained", "search_gan", "search_uniform",
          "hybrid_exact", "hybrid_exact_uniform")
_THESIS_ROWS = tuple(m.name for m in _thesis_rows())
PRESETS: Mapping[str, Preset] = MappingProxyType({
    "quick": Preset("quick", n_maps=12, seeds=5, timesteps=20_000, eval_every=1000, methods=_QUICK,
                    search_ns=(1, 10, 100, 1000), search_exact_max=1000, hybrid_n=10, hybrid_exact_n=1000,
                    n_boot=500),
    # sized for under an hour on 2 shared cores: the discriminator's gradient costs ~15-20 us per table-step
    "standard": Preset("standard", n_maps=20, seeds=5, timesteps=100_000, eval_every=5000,
                       methods=_methods(_THESIS_ROWS, ("hybrid_uniform",)), search_ns=(1, 10, 1000, 5000, 10_000),
                       search_exact_max=10_000, hybrid_n=100, hybrid_exact_n=10_000),
    "thesis": Preset("thesis", n_maps=None, seeds=5, timesteps=500_000, eval_every=5000, methods=_THESIS_ROWS,
                     search_exact_max=10_000),
    # 8x8 maps (needs an 8x8 prior, --prior): the quick preset's methods and controls, the 200-step limit.
    # About 10 minutes on 2 shared CPU cores (with three mixture rows). 8x8 episodes run ~50 steps, so at
    # 50k timesteps only about half of the runs pass the thesis's 1,000-episode warm-up of the gradient rows.
    "8x8": Preset("8x8", n_maps=12, seeds=3, timesteps=50_000, eval_every=2500, methods=_QUICK,
                  search_ns=(1, 10, 100, 1000), search_exact_max=1000, hybrid_n=10, hybrid_exact_n=1000, n_boot=500,
                  map_size=8),
    # the experience-conditioned prior's rows and the yardstick beside both vanillas (the shipped conditional
    # prior; about 15 minutes on 2 shared cores)
    "conditional": Preset("conditional", n_maps=100, seeds=5, timesteps=50_000, eval_every=1000,
                          methods=("vanilla_tuned", "vanilla", *CONDITIONAL_METHODS), success_at=10_000),
})
