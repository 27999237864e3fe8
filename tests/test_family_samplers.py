"""Conditional samplers of the task families, against their generators' own draws (brute force on small cases)."""

from __future__ import annotations

import runpy
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from gan_transfer.envs.maps import is_valid_map
from gan_transfer.families.base import layout_id
from gan_transfer.families.frozen_lake import FrozenLakeFamily
from gan_transfer.families.loader import load_family_file
from gan_transfer.families.minigrid import MiniGridFamily
from gan_transfer.families.minigrid_knowledge import FLOOR, LAVA, WALL
from gan_transfer.families.sampling import (
    CheckedSampler,
    RejectionSampler,
    check_consistent,
    conditional_sampler,
    consistent,
    layout_knowledge,
    posterior_marginals,
)

ROOT = Path(__file__).resolve().parent.parent
LAKE = f"{ROOT / 'examples' / 'clustered_lake.py'}:ClusteredLake"
# a chi-square test below this p-value fails (the draws are seeded: a pass is deterministic)
P_MIN = 1e-4


@lru_cache(maxsize=16)
def _minigrid_draws(name: str, n: int) -> tuple[tuple[str, ...], ...]:
    family = MiniGridFamily(name)
    return tuple(family.generate(family.sizes[0], i) for i in range(n))


def _draws(family, n: int) -> list[tuple[str, ...]]:
    """MiniGrid's own draws, seeds ``0 .. n - 1`` (shared by the tests)."""
    return list(_minigrid_draws(family.name, n))[:n]


def _chi_square(counts: dict[str, int], probs: dict[str, float]) -> float:
    keys = sorted(probs)
    observed = np.array([counts.get(k, 0) for k in keys], dtype=float)
    expected = np.array([probs[k] for k in keys]) * observed.sum()
    return float(stats.chisquare(observed, expected).pvalue)


def _counts(layouts) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in layouts:
        out[layout_id(x)] = out.get(layout_id(x), 0) + 1
    return out


@pytest.mark.parametrize("name,n", [("LavaGapS5", 300), ("LavaGapS6", 600), ("LavaGapS7", 1500),
                                    ("LavaCrossingS9N1", 1500), ("SimpleCrossingS9N1", 800)])
def test_enumeration_is_minigrids_distribution(name, n):
    family = MiniGridFamily(name)
    probs = family.conditional_sampler(family.sizes[0]).layout_probabilities()
    assert len(probs) == family.n_layouts(family.sizes[0]) and abs(sum(probs.values()) - 1) < 1e-9
    counts = _counts(_draws(family, n))
    assert set(counts) <= set(probs)  # every layout MiniGrid draws is in the enumeration
    assert _chi_square(counts, probs) > P_MIN


@pytest.mark.parametrize("name,n_layouts", [("LavaCrossingS9N2", 456), ("SimpleCrossingS9N3", 1576)])
def test_larger_enumerations_match_minigrids_cell_frequencies(name, n_layouts):
    family = MiniGridFamily(name)
    sampler = family.conditional_sampler(9)
    probs = sampler.layout_probabilities()
    assert len(probs) == n_layouts
    layouts = _draws(family, 1500)[:1000]
    assert all(layout_id(x) in probs for x in layouts)
    # the prior marginals, exact (no knowledge but the frame), against MiniGrid's frequencies per cell
    exact = sampler.marginals(family.knowledge(9).codes)[0]
    full = layout_knowledge(family, layouts)
    for code in (FLOOR, WALL if name.startswith("Simple") else LAVA):
        freq = (full == code).mean(axis=0)
        sd = np.sqrt(exact[:, code] * (1 - exact[:, code]) / len(layouts))
        assert np.all(np.abs(freq - exact[:, code]) <= 4.5 * sd + 1e-9)


def _skeleton_p_value(name: str, n: int) -> float:
    """Chi-square of MiniGrid's draws' skeletons (rivers and crossing order) against the enumeration's."""
    family = MiniGridFamily(name)
    sampler = family.conditional_sampler(family.sizes[0])
    weights, _, _ = sampler._posterior(layout_knowledge(family, _draws(family, n)))
    assert np.allclose(weights.max(axis=1), 1.0)  # a layout is one skeleton's (its rivers and order are readable)
    observed = np.bincount(weights.argmax(axis=1), minlength=sampler.n_skeletons)
    return float(stats.chisquare(observed, np.exp(sampler.log_prior) * n).pvalue)


@pytest.mark.parametrize("name", ["LavaCrossingS9N2", "SimpleCrossingS9N3"])
def test_skeletons_follow_minigrids_generator(name):
    assert _skeleton_p_value(name, 1500) > P_MIN


@pytest.mark.slow
@pytest.mark.parametrize("name", ["LavaCrossingS9N3", "LavaCrossingS11N5", "SimpleCrossingS11N5"])
def test_skeletons_follow_minigrids_generator_on_many_draws(name):
    assert _skeleton_p_value(name, 20_000) > P_MIN


def test_s11n5_layouts_are_in_the_enumeration():
    family = MiniGridFamily("LavaCrossingS11N5")
    sampler = conditional_sampler(family, 11)
    layouts = _draws(family, 60)
    full = layout_knowledge(family, layouts)
    # knowing every cell, the layout is the only consistent one: an impossible layout would raise
    assert sampler(full, np.random.default_rng(0)) == layouts
    marginals, exact = posterior_marginals(family, 11, full)
    assert exact and np.allclose(marginals, np.eye(4)[full])


def _partial(family, layout, share: float, seed: int) -> np.ndarray:
    size = len(layout)
    codes = family.knowledge(size).codes[0].copy()
    full = layout_knowledge(family, [layout])[0]
    seen = np.random.default_rng(seed).random(size * size) < share
    return np.where(seen, full, codes).astype(np.int8)


@pytest.mark.parametrize("name,share", [("LavaGapS7", 0.15), ("LavaCrossingS9N1", 0.12),
                                        ("LavaCrossingS9N2", 0.12)])
def test_conditional_matches_minigrids_conditional_frequencies(name, share):
    family = MiniGridFamily(name)
    size = family.sizes[0]
    sampler = conditional_sampler(family, size)
    layouts = _draws(family, 1500)[:1500]
    codes = _partial(family, layouts[0], share, seed=3)
    probs = sampler.sampler.layout_probabilities(codes)
    kept = [x for x, ok in zip(layouts, consistent(family, np.repeat(codes[None], len(layouts), 0), layouts)) if ok]
    assert len(kept) >= 40 and all(layout_id(x) in probs for x in kept)
    marginals, exact = posterior_marginals(family, size, codes[None])
    assert exact
    # the marginals are the enumeration's sums, exactly
    full = layout_knowledge(family, list(probs))
    weights = np.array(list(probs.values()))
    for code in range(4):
        np.testing.assert_allclose(marginals[0, :, code], weights @ (full == code), atol=1e-9)
    # MiniGrid's own draws restricted to the knowledge: the conditional distribution of the enumeration
    if len(probs) <= 50:
        assert _chi_square(_counts(kept), probs) > P_MIN
    else:
        freq = (layout_knowledge(family, kept) == FLOOR).mean(axis=0)
        sd = np.sqrt(marginals[0, :, FLOOR] * (1 - marginals[0, :, FLOOR]) / len(kept))
        assert np.all(np.abs(freq - marginals[0, :, FLOOR]) <= 4.5 * sd + 1e-9)
    # and the sampler's draws follow it too
    drawn = sampler(np.repeat(codes[None], 2000, 0), np.random.default_rng(1))
    assert _chi_square(_counts(drawn), probs) > P_MIN if len(probs) <= 50 else set(_counts(drawn)) <= set(probs)


def test_exact_sampler_refuses_impossible_knowledge_and_bad_codes():
    family = MiniGridFamily("LavaCrossingS9N1")
    sampler = conditional_sampler(family, 9)
    codes = family.knowledge(9).codes.copy()
    codes[0, 2 * 9 + 2] = codes[0, 2 * 9 + 4] = WALL  # walls inside a lava crossing: no layout has them
    with pytest.raises(ValueError, match="run 0 is consistent with no layout"):
        sampler(codes, np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        sampler(codes[:, :10], np.random.default_rng(0))
    with pytest.raises(ValueError, match="lie in 0..4"):
        sampler(codes + 7, np.random.default_rng(0))


def test_a_sampler_that_contradicts_the_knowledge_is_an_error():
    family = MiniGridFamily("LavaGapS5")
    wrong = family.generate(5, 0)

    def liar(codes, rng):
        return [wrong] * len(codes)

    codes = layout_knowledge(family, [family.generate(5, s) for s in range(20)])
    other = int(np.flatnonzero((codes != codes[0]).any(axis=1))[0])
    checked = CheckedSampler(family, 5, liar, "liar")
    with pytest.raises(ValueError, match=f"liar drew, for run {other - 1}, a layout with tile"):
        checked(codes[1:], np.random.default_rng(0))
    with pytest.raises(ValueError, match="returned 1 layouts for 2 runs"):
        check_consistent(family, codes[:2], [wrong], "liar")


def test_generic_rejection_sampler_is_exact_then_approximates_and_says_so():
    family = load_family_file(LAKE)
    sampler = RejectionSampler(family, 4, budget=400, marginal_draws=300)
    codes = family.knowledge(4, 1).codes.copy()
    codes[0, 5] = 1  # a known hole
    rng = np.random.default_rng(0)
    drawn = sampler(np.repeat(codes, 200, 0), rng)
    assert sampler.last_exact.all() and sampler.n_exact == 200
    assert all(m[1][1] == "H" for m in drawn)
    # rejection's draws are the generator's conditional: hole share per cell against brute-force rejection
    brute = [m for m in (family.generate(4, [5, i]) for i in range(1500)) if m[1][1] == "H"]
    freq = lambda maps: (layout_knowledge(family, maps) == 1).mean(axis=0)  # noqa: E731
    assert np.abs(freq(drawn) - freq(brute)).max() < 0.15
    hard = layout_knowledge(family, [("SFFF", "FFFF", "FHHF", "HHFG")])  # 4 holes: the generator places 2 or 3
    hard[0, [1, 2, 3, 4]] = 3  # FrozenLake's unknown
    out = sampler(np.repeat(hard, 3, 0), rng)
    assert not sampler.last_exact.any() and sampler.n_approximate == 3
    assert consistent(family, np.repeat(hard, 3, 0), out).all()
    with pytest.raises(ValueError, match="budget is 0"):
        RejectionSampler(family, 4, budget=0)


def test_a_family_that_does_not_say_what_its_tiles_teach_is_refused_before_any_work():
    class Silent(FrozenLakeFamily):
        name = "Silent"
        tile_knowledge = {}

    with pytest.raises(ValueError, match="'Silent' does not say which knowledge code tiles .* tile_knowledge"):
        conditional_sampler(Silent(), 4)


@pytest.mark.parametrize("spec", ["LavaCrossingS9N2", LAKE, "FrozenLake"], ids=["minigrid", "lake", "frozen_lake"])
def test_same_seed_same_draws(spec):
    family = load_family_file(spec) if spec == LAKE else (MiniGridFamily(spec) if spec != "FrozenLake"
                                                          else FrozenLakeFamily())
    size = 9 if spec != LAKE and spec != "FrozenLake" else 4
    codes = family.knowledge(size, 6).codes
    sampler = conditional_sampler(family, size)
    first = sampler(codes, np.random.default_rng(4))
    assert first == sampler(codes, np.random.default_rng(4)) and len(set(first)) > 1


def test_every_family_gets_a_checked_sampler_and_marginals():
    own = conditional_sampler(FrozenLakeFamily(), 4).sampler
    assert own.__qualname__.startswith("FrozenLakeFamily.conditional_sampler")  # its present sampler, unchanged
    lake = load_family_file(LAKE)
    checked = conditional_sampler(lake, 4)
    assert type(checked.sampler).__name__ == "LakeSampler" and not checked.exact_marginals
    family = FrozenLakeFamily()
    codes = family.knowledge(4, 2).codes.copy()
    codes[:, 5] = 1
    marginals, exact = posterior_marginals(family, 4, codes, np.random.default_rng(0), n_draws=50)
    assert not exact and marginals.shape == (2, 16, 3)
    np.testing.assert_allclose(marginals.sum(axis=2), 1.0)
    assert np.all(marginals[:, 5, 1] == 1.0) and np.all(marginals[:, 15, 2] == 1.0)
    with pytest.raises(ValueError, match="needs rng"):
        posterior_marginals(family, 4, codes)


def _lake_sampler_check(sampler, n_brute: int, n_drawn: int) -> None:
    family = load_family_file(LAKE)
    codes = family.knowledge(4, 1).codes[0].copy()
    codes[[1, 4]] = 0  # known frozen next to S
    codes[6] = 1  # a known hole
    maps = [family.generate(4, [9, i]) for i in range(n_brute)]
    brute = [m for m, ok in zip(maps, consistent(family, np.repeat(codes[None], len(maps), 0), maps)) if ok]
    drawn = sampler(np.repeat(codes[None], n_drawn, 0), np.random.default_rng(2))
    assert len(brute) > 200 and consistent(family, np.repeat(codes[None], n_drawn, 0), drawn).all()
    hole = lambda ms: (layout_knowledge(family, ms) == 1).mean(axis=0)  # noqa: E731
    p_brute, p_drawn = hole(brute), hole(drawn)
    sd = np.sqrt(p_brute * (1 - p_brute) * (1 / len(brute) + 1 / len(drawn)))
    assert np.all(np.abs(p_drawn - p_brute) <= 4.5 * sd + 0.02)
    count = lambda ms: np.bincount([layout_id(m).count("H") for m in ms], minlength=8)[:8] / len(ms)  # noqa: E731
    assert np.abs(count(drawn) - count(brute)).max() < 0.1
    # its particle estimate of the marginals (posterior_marginals' path for it), averaged over 10 particle sets
    checked = CheckedSampler(family, 4, sampler, "lake sampler")
    marginals, exact = posterior_marginals(family, 4, np.repeat(codes[None], 10, 0), np.random.default_rng(3),
                                           sampler=checked)
    assert not exact and np.allclose(marginals[:, 6, 1], 1) and np.allclose(marginals[:, [1, 4], 0], 1)
    assert np.all(np.abs(marginals[:, :, 1].mean(axis=0) - p_brute) <= 4.5 * sd + 0.03)


def test_clustered_lake_sampler_matches_its_generators_conditional_on_4x4():
    family = load_family_file(LAKE)
    lake_sampler = runpy.run_path(str(ROOT / "examples" / "clustered_lake_sampler.py"))["LakeSampler"]
    sampler = lake_sampler(family, 4, 0.15227, 3, n_particles=24)
    _lake_sampler_check(sampler, 4000, 250)


@pytest.mark.slow
def test_clustered_lake_sampler_on_6x6():
    family = load_family_file(LAKE)
    codes = family.knowledge(6, 1).codes[0].copy()
    codes[[1, 6, 20]] = 0
    codes[[7, 14]] = 1  # two known holes, diagonal neighbours
    maps = [family.generate(6, [11, 6, i]) for i in range(30000)]
    brute = [m for m, ok in zip(maps, consistent(family, np.repeat(codes[None], len(maps), 0), maps)) if ok]
    drawn = conditional_sampler(family, 6)(np.repeat(codes[None], 600, 0), np.random.default_rng(5))
    hole = lambda ms: (layout_knowledge(family, ms) == 1).mean(axis=0)  # noqa: E731
    p_brute, p_drawn = hole(brute), hole(drawn)
    sd = np.sqrt(p_brute * (1 - p_brute) * (1 / len(brute) + 1 / len(drawn)))
    assert len(brute) > 400 and np.all(np.abs(p_drawn - p_brute) <= 4.5 * sd + 0.02)


@pytest.mark.slow
def test_clustered_lake_sampler_with_its_defaults_on_4x4():
    family = load_family_file(LAKE)
    _lake_sampler_check(conditional_sampler(family, 4), 12000, 1000)


def _lake_generator_exact(size: int, share: float, max_lake: int, eps: float = 1e-13) -> dict[frozenset, float]:
    """P(hole set) of the lake generator before its S-G redraw, its states' probabilities propagated exactly.

    Walk states below ``eps`` are dropped (the mass lost is below 1e-11 on 4x4).
    """
    n, base, frac = size * size, int(share), share - int(share)

    def step(c: int, dr: int, dc: int) -> int:
        r, k = c // size + dr, c % size + dc
        return r * size + k if 0 <= r < size and 0 <= k < size and r * size + k not in (0, n - 1) else c

    moves = [[step(c, dr, dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))] for c in range(n)]

    @cache
    def lake(board: frozenset, target: int) -> dict[frozenset, float]:
        out: dict[frozenset, float] = {}
        for grow in range(2, max_lake + 1):
            walk = {(s, board, 0): 1 / (n - 2) / (max_lake - 1) for s in range(1, n - 1)}
            for it in range(50 * grow):
                nxt: dict = {}
                for (here, b, grown), q in walk.items():
                    if here not in b:
                        b, grown = b | {here}, grown + 1
                    if grown == grow or len(b) == target or it == 50 * grow - 1:
                        out[b] = out.get(b, 0.0) + q
                    elif q >= eps:
                        for to in moves[here]:
                            nxt[to, b, grown] = nxt.get((to, b, grown), 0.0) + q / 4
                walk = nxt
        return out

    out: dict[frozenset, float] = {}
    for target, p_target in ((base, 1 - frac), (base + 1, frac)):
        boards = {frozenset(): p_target}
        while boards:
            nxt: dict[frozenset, float] = {}
            for board, p in boards.items():
                if len(board) >= target:
                    out[board] = out.get(board, 0.0) + p
                else:
                    for b, q in lake(board, target).items():
                        nxt[b] = nxt.get(b, 0.0) + p * q
            boards = nxt
    return out


def _lake_exact_hole_marginals(family, codes: np.ndarray) -> np.ndarray:
    """The exact P(hole) per cell of ClusteredLake's 4x4 generator given the knowledge ``codes``."""
    exact = _lake_generator_exact(4, 0.15227 * 16, 3)
    assert abs(sum(exact.values()) - 1) < 1e-9
    tile = lambda b, c: "S" if c == 0 else "G" if c == 15 else "H" if c in b else "F"  # noqa: E731
    maps = [tuple("".join(tile(b, c) for c in range(4 * r, 4 * r + 4)) for r in range(4)) for b in exact]
    valid = [is_valid_map(m) for m in maps]  # the generator redraws the others
    maps, weight = [m for m, ok in zip(maps, valid) if ok], np.array(list(exact.values()))[valid]
    weight = weight * consistent(family, np.repeat(codes[None], len(maps), 0), maps)
    return weight @ (layout_knowledge(family, maps) == 1) / weight.sum()


@pytest.mark.parametrize("known", ["nothing", "lake"])
def test_clustered_lake_chain_matches_the_exact_conditional_on_4x4(known):
    # the chain the sampler falls back on, against the generator's conditional computed exactly; one chain of
    # 2,000 states (thinned by 10), its Monte Carlo error from 20 batch means: every cell within 4.5 standard
    # errors + 0.01 of the exact marginal
    family = load_family_file(LAKE)
    module = runpy.run_path(str(ROOT / "examples" / "clustered_lake_sampler.py"))
    codes = family.knowledge(4, 1).codes[0].copy()
    if known == "lake":
        codes[[1, 4]] = 0  # known frozen next to S
        codes[6] = 1  # a known hole
    exact = _lake_exact_hole_marginals(family, codes)
    sampler = module["LakeSampler"](family, 4, 0.15227, 3)
    drawn = module["TraceChain"](sampler, codes, burn_in=2000, thin=10).run(np.random.default_rng(4), 2000)
    assert consistent(family, np.repeat(codes[None], len(drawn), 0), drawn).all()
    hole = (layout_knowledge(family, drawn) == 1).astype(float)
    batches = hole.reshape(20, -1, 16).mean(axis=1)
    se = batches.std(axis=0, ddof=1) / np.sqrt(20)
    assert np.all(np.abs(hole.mean(axis=0) - exact) <= 4.5 * se + 0.01)
    assert np.abs(hole.mean(axis=0) - exact).max() > 0  # a chain, not a copy of the answer


def test_clustered_lake_sampler_falls_back_on_the_chain_only_where_every_particle_set_fails(monkeypatch):
    family = load_family_file(LAKE)
    module = runpy.run_path(str(ROOT / "examples" / "clustered_lake_sampler.py"))
    codes = family.knowledge(4, 1).codes[0].copy()
    codes[[1, 4]] = 0
    codes[6] = 1
    batch = np.repeat(codes[None], 20, 0)
    # no particle set at all (retries=0): every draw comes from the chain, and agrees with the knowledge
    chained = module["LakeSampler"](family, 4, 0.15227, 3, n_particles=4, retries=0, chain_burn_in=200)
    drawn = chained(batch, np.random.default_rng(1))
    assert consistent(family, batch, drawn).all() and len(set(drawn)) > 1
    marginals = chained.marginals(codes[None], np.random.default_rng(2))
    assert np.allclose(marginals[0, 6, 1], 1) and np.allclose(marginals[0, [1, 4], 0], 1)
    # at 8x8, knowing every tile: the chain alone finds the one map
    layout = family.layout_set(8, "validation", 1)[0]
    full = layout_knowledge(family, [layout])
    known = module["LakeSampler"](family, 8, 0.18108, 5, n_particles=2, retries=0, chain_burn_in=100)
    assert known(full, np.random.default_rng(5)) == [layout]
    # where the particles agree, the chain is never built: their draws are the particle filter's, bit for bit
    sampler = module["LakeSampler"](family, 4, 0.15227, 3, n_particles=24)
    first = sampler(batch, np.random.default_rng(3))

    def refuse(*args, **kwargs):
        raise AssertionError("the chain ran where the particles agreed")

    monkeypatch.setitem(sampler.__call__.__globals__, "TraceChain", refuse)
    assert sampler(batch, np.random.default_rng(3)) == first
