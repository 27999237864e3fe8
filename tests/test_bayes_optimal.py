"""The Bayes-optimal solver (gan_transfer.families.bayes_optimal) against a brute-force recursion over histories."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from gan_transfer.families.bayes_optimal import belief_model, solve_bayes_optimal
from gan_transfer.families.minigrid import MiniGridFamily

#: hand-made 5x5 layouts under LavaGapS5's rules (start (1, 1) facing east, goal (3, 3)): walls and lava inside
HAND_MADE = (
    ("WWWWW", "WSFLW", "WFWFW", "WFFGW", "WWWWW"),
    ("WWWWW", "WSFFW", "WLWFW", "WFFGW", "WWWWW"),
    ("WWWWW", "WSLFW", "WFFFW", "WFLGW", "WWWWW"),
    ("WWWWW", "WSFFW", "WFFLW", "WWFGW", "WWWWW"),
)


def brute_force(family, layouts, prior, depth: int) -> float:
    """The least expected steps to the first goal over every policy of at most ``depth`` steps on every layout.

    A direct recursion over histories that knows nothing of the package's knowledge rule or of beliefs: the agent
    observes each step's raw outcome (next state, reward, termination), and the layouts it cannot yet tell apart
    are those that gave the same outcomes to the same actions. Lava (a terminal step without the goal) puts it
    back on the start. A policy that leaves some layout short of the goal after ``depth`` steps costs infinity;
    from the depth of the longest run of an optimal policy on, the value is the optimum.
    """
    model = family.exact_model(list(layouts))
    start = int(model.start[0])

    @functools.cache
    def best(consistent: tuple[int, ...], s: int, left: int) -> float:
        if left == 0:
            return math.inf
        mass = sum(prior[i] for i in consistent)
        out = math.inf
        for a in range(model.n_actions):
            groups: dict[tuple, list[int]] = {}
            for i in consistent:
                nxt = int(model.next_states[i, s, a, 0])
                seen = (nxt, float(model.rewards[i, s, a, 0]), bool(model.terminal[i, nxt]))
                groups.setdefault(seen, []).append(i)
            cost = 1.0
            for (nxt, _, terminal), members in groups.items():
                if model.success[members[0], nxt]:
                    continue
                p = sum(prior[i] for i in members) / mass
                cost += p * best(tuple(members), start if terminal else nxt, left - 1)
            out = min(out, cost)
        return out

    return best(tuple(range(len(layouts))), start, depth)


@pytest.mark.parametrize("prior", [(0.4, 0.3, 0.2, 0.1), (0.25, 0.25, 0.25, 0.25)])
def test_solver_matches_brute_force_on_hand_made_layouts(prior):
    family = MiniGridFamily("LavaGapS5")
    solution = solve_bayes_optimal(belief_model(family, HAND_MADE, prior))
    steps, longest = solution.policy_steps()
    brute = brute_force(family, HAND_MADE, prior, depth=int(steps.max()) + 2)
    assert solution.value == pytest.approx(brute, abs=1e-9)
    # the policy it returns achieves the value on each layout, and no shorter horizon does better
    assert float(np.dot(steps, prior)) == pytest.approx(solution.value, abs=1e-9)
    assert brute_force(family, HAND_MADE, prior, depth=int(steps.max()) + 8) == pytest.approx(brute, abs=1e-9)
    assert longest <= steps.max()


def test_solver_matches_brute_force_on_two_and_three_layouts():
    family = MiniGridFamily("LavaGapS5")
    for layouts, prior in ((HAND_MADE[:2], (0.7, 0.3)), (HAND_MADE[1:], (0.2, 0.5, 0.3))):
        solution = solve_bayes_optimal(belief_model(family, layouts, prior))
        steps, _ = solution.policy_steps()
        assert solution.value == pytest.approx(brute_force(family, layouts, prior, int(steps.max()) + 2), abs=1e-9)


def test_one_layout_is_its_shortest_path():
    family = MiniGridFamily("LavaGapS5")
    # known layout: east, east, right, forward, forward = 5 steps to the goal at (3, 3)
    solution = solve_bayes_optimal(belief_model(family, HAND_MADE[1:2], (1.0,)))
    assert solution.value == 5.0 and solution.n_beliefs == 1


@pytest.mark.parametrize("name,size,n_layouts,n_beliefs", [("LavaGapS5", 5, 3, 7), ("LavaGapS6", 6, 8, 38)])
def test_lava_gap_against_brute_force_on_the_generator(name, size, n_layouts, n_beliefs):
    family = MiniGridFamily(name)
    probs = family.conditional_sampler(size).layout_probabilities()
    ids = sorted(probs)
    prior = [probs[i] for i in ids]
    solution = solve_bayes_optimal(belief_model(family, ids, prior))
    steps, _ = solution.policy_steps()
    assert len(ids) == n_layouts and solution.n_beliefs == n_beliefs
    assert solution.value == pytest.approx(brute_force(family, ids, prior, int(steps.max()) + 2), abs=1e-9)


def test_bad_input_is_refused_before_work():
    family = MiniGridFamily("LavaGapS5")
    with pytest.raises(ValueError, match="summing to 1"):
        belief_model(family, HAND_MADE[:2], (0.5, 0.6))
    with pytest.raises(ValueError, match="distinct"):
        belief_model(family, (HAND_MADE[0], HAND_MADE[0]), (0.5, 0.5))
    with pytest.raises(ValueError, match="1..64 layouts"):
        belief_model(family, [], ())
    with pytest.raises(ValueError, match="positive"):
        belief_model(family, HAND_MADE[:2], (1.0, 0.0))
