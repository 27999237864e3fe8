"""The exact posterior planner (row ``exact_posterior_planner``): its plans against a brute-force enumeration."""

from __future__ import annotations

import numpy as np
import pytest

import gan_transfer.benchmark.families as fb
from gan_transfer.engine import KnowledgeTracking, run_lockstep
from gan_transfer.engine.belief_planner import plan_on_belief
from gan_transfer.engine.family_posterior import ExactPosteriorPlanner
from gan_transfer.families.registry import get_family
from gan_transfer.families.sampling import layout_knowledge


def brute_marginals(family, size: int, codes: np.ndarray) -> np.ndarray:
    """``[n_cells, 4]`` one run's marginals by listing every layout of a LavaGap family.

    LavaGap's generator draws the lava column and its gap uniformly and independently, and each (column, gap) pair
    is its own layout: every layout has the same prior probability, so the posterior is uniform over the layouts
    that agree with the knowledge.
    """
    layouts = list(family.layout_set(size, "all", 0))
    full = layout_knowledge(family, layouts)  # [L, n_cells]
    unknown = len(family.knowledge_codes) - 1
    kept = full[((codes[None] == unknown) | (codes[None] == full)).all(axis=1)]
    assert len(kept)
    return np.stack([(kept == k).mean(axis=0) for k in range(unknown)], axis=1)


@pytest.mark.parametrize("name,size", [("LavaGapS5", 5), ("LavaGapS6", 6), ("LavaGapS7", 7)])
def test_exact_planner_plans_on_the_enumerated_marginals(name, size):
    family = get_family(name)
    layouts = list(family.layout_set(size, "all", 0))
    assert len(layouts) == (size - 4) * (size - 2)  # the uniform (column, gap) pairs the brute force assumes
    planner = ExactPosteriorPlanner(gamma=0.99)
    n = len(layouts)
    res = run_lockstep(layouts, np.arange(n), np.zeros(n, dtype=np.int64), 200, 200, epsilon=0.05, td=False,
                       family=family, components=[KnowledgeTracking(), planner])
    assert planner.classes == ("floor", "lava")
    assert planner.plans.min() >= 1 and (planner.plans > 1).any()  # replans on learnt knowledge too
    unknown_code = len(family.knowledge_codes) - 1
    for i in range(n):
        codes = planner._planned[i]  # the knowledge of the run's last plan
        brute = brute_marginals(family, size, codes)
        np.testing.assert_allclose(planner.sampler.marginals(codes[None])[0], brute, atol=1e-12)
        unknown = codes == unknown_code
        belief = np.where(unknown[:, None], brute[:, [0, 2]], np.eye(2)[(codes == 2).astype(int)])
        q = plan_on_belief(family, size, codes, belief, ("floor", "lava"), 0.99, tol=1e-13)
        # the run's plan was warm-started (sweeps to 1e-8): equal within the sweeps' tolerance, the same choices
        np.testing.assert_allclose(res.q_tables[i], q, atol=1e-5)
        top = np.sort(q, axis=1)
        clear = top[:, -1] - top[:, -2] > 1e-4
        np.testing.assert_array_equal(res.q_tables[i].argmax(axis=1)[clear], q.argmax(axis=1)[clear])


def test_exact_row_refuses_a_family_without_exact_marginals(tmp_path):
    family = fb.resolve_family(fb.EXAMPLE_FAMILY)
    with pytest.raises(ValueError, match="row 'exact_posterior_planner' needs exact conditional marginals"):
        fb.check_rows(family, 6, ("model_based", fb.EXACT_ROW))
    assert any(name == fb.EXACT_ROW for e in fb.FAMILIES_PRESET.entries if "ClusteredLake" in e.family
               for name, _ in e.skip)


def test_exact_row_runs_on_a_minigrid_family_and_keeps_the_other_hashes(tmp_path):
    family = get_family("LavaCrossingS9N2")
    grid = fb.evaluation_grid(100)
    row = fb.FAMILY_ROWS[fb.EXACT_ROW]
    assert row.settings()["planner"] == "exact_marginals" and "n_draws" not in row.settings()
    assert fb.config_hash(family, row, 100, grid, ["x"]) != \
        fb.config_hash(family, fb.FAMILY_ROWS["posterior_planner"], 100, grid, ["x"])
    assert "32 draws" in fb.FAMILY_ROWS["posterior_planner"].label and "exact" in row.label
    (run,) = fb.run_families(out=tmp_path, families=["LavaCrossingS9N2"], n_layouts=2, seeds=1, timesteps=300,
                             rows=("model_based", "posterior_planner", fb.EXACT_ROW, "prior"))
    res = fb.read_row_result(fb.result_path(run.folder, fb.EXACT_ROW, 0), run.hashes[fb.EXACT_ROW])
    assert res["success"][:, -1].min() > 0
    report = (tmp_path / "report.md").read_text()
    assert "x the exact posterior planner's" in report and "x the 32-draw posterior planner's" in report
    header = (tmp_path / "summary.csv").read_text().splitlines()[0]
    assert "ratio_exact_posterior_planner,ratio_exact_posterior_planner_low" in header
