"""A named set asked for more layouts than its seed range can give stops drawing once it has met every layout.

``train-family-prior --n-train`` at a family's whole count used to draw all 1,000,000 seeds of the train set
(minutes) before its error: the held-out layouts it excludes are among the family's, so fewer remain.
"""

from __future__ import annotations

import pytest

from gan_transfer.families.loader import resolve_family
from gan_transfer.prior.family_train import family_sets


def test_exhausted_set_stops_once_every_layout_was_met(monkeypatch: pytest.MonkeyPatch) -> None:
    family = resolve_family("SimpleCrossingS9N2")  # 456 distinct layouts, 130 of them held out from training
    draws = 0
    generate = family.generate

    def counted(size: int, seed: int):
        nonlocal draws
        draws += 1
        return generate(size, seed)

    monkeypatch.setattr(family, "generate", counted)
    train, validation = family_sets(family, 9, 456, 50)
    assert len(validation) == 50
    assert len(train) == 326  # every layout that is not held out: what the shipped prior trained on
    held_out = {family.canonical_id(x) for x in validation}
    assert not held_out & {family.canonical_id(x) for x in train}
    assert draws < 100_000  # the seed range holds 1,000,000 per set


def test_exhausted_set_error_names_what_it_holds() -> None:
    family = resolve_family("SimpleCrossingS9N2")
    validation = family.layout_set(9, "validation", 50)
    with pytest.raises(ValueError, match=r"holds only 406 distinct layouts \(asked 456\)"):
        family.layout_set(9, "train", 456, exclude=validation)
