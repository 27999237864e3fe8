"""The families preset's learning rows read the shipped tuned-baselines record: one search per entry at its budget."""

from __future__ import annotations

import pytest

from gan_transfer.benchmark.families import (
    BUDGET_LADDER,
    FAMILIES_PRESET,
    SHIPPED_FAMILY_RECORD,
    effective_record,
    held_out_layouts,
    resolve_family,
    resolved_rows,
)
from gan_transfer.benchmark.tune_family import holds_search, read_family_record, validation_layouts
from gan_transfer.families.base import layout_id

LEARNING_ROWS = ("vanilla", "optimistic", "ucb")


@pytest.mark.parametrize("entry", FAMILIES_PRESET.entries, ids=lambda e: f"{e.family.split(':')[-1]}_{e.size}")
def test_every_entry_has_its_search_on_validation_layouts(entry):
    family = resolve_family(entry.family)
    assert entry.timesteps in BUDGET_LADDER
    assert holds_search(SHIPPED_FAMILY_RECORD, family, entry.size, entry.timesteps)
    search = next(s for s in read_family_record(SHIPPED_FAMILY_RECORD)["searches"]
                  if s["family"] == family.describe() and s["size"] == entry.size and s["budget"] == entry.timesteps)
    layouts, split = validation_layouts(family, entry.size, len(search["layout_ids"]))
    assert search["split"] == split and search["layout_ids"] == [layout_id(x) for x in layouts]
    tested = {layout_id(x) for x in held_out_layouts(family, entry.size, FAMILIES_PRESET.n_layouts)}
    assert not tested & set(search["layout_ids"])  # tuned on validation layouts, never on the test ones
    assert set(search["baseline_kinds"]) == set(LEARNING_ROWS)


def test_rows_take_the_shipped_settings_by_default_and_only_at_a_searched_budget():
    entry = FAMILIES_PRESET.entries[0]
    family = resolve_family(entry.family)
    rows = resolved_rows(family, entry.size, entry.timesteps, LEARNING_ROWS)
    assert effective_record(family, entry.size, entry.timesteps, None) == SHIPPED_FAMILY_RECORD
    chosen = next(s for s in read_family_record(SHIPPED_FAMILY_RECORD)["searches"]
                  if s["family"] == family.describe() and s["budget"] == entry.timesteps)["baseline_kinds"]
    for name in LEARNING_ROWS:
        assert "tuned on validation layouts" in rows[name].label
        assert dict(rows[name].spec.q_overrides) == chosen[name]["chosen"]["settings"]
    untuned = resolved_rows(family, entry.size, 1234, LEARNING_ROWS)  # no search at this budget: the base rows
    assert effective_record(family, entry.size, 1234, None) is None
    assert all("tuned on validation layouts" not in untuned[n].label for n in LEARNING_ROWS)


def test_an_explicit_record_without_the_search_is_an_error(tmp_path):
    entry = FAMILIES_PRESET.entries[0]
    family = resolve_family(entry.family)
    with pytest.raises(ValueError, match="holds no search"):
        resolved_rows(family, entry.size, 1234, LEARNING_ROWS, tuned_record=SHIPPED_FAMILY_RECORD)


def test_the_preset_leaves_out_the_rows_an_entry_skips_unless_named(tmp_path):
    from gan_transfer.benchmark.families import EXAMPLE_FAMILY, run_families

    lines: list[str] = []
    runs = run_families(out=tmp_path, families=[EXAMPLE_FAMILY], sizes=[8], n_layouts=1, seeds=1, timesteps=20,
                        rows=None, report=False, log=lines.append)
    assert [r.size for r in runs] == [8]
    assert "posterior_planner" not in runs[0].hashes and "psrl" in runs[0].hashes
    assert any("posterior_planner: left out by the preset" in line for line in lines)
    named = run_families(out=tmp_path / "named", families=[EXAMPLE_FAMILY], sizes=[8], n_layouts=1, seeds=1,
                         timesteps=20, rows=["model_based", "posterior_planner"], report=False)
    assert set(named[0].hashes) == {"model_based", "posterior_planner"}
