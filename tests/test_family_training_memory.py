"""``train-family-prior``'s memory is bounded before any work at the worst case of every count it accepts, the
planners' states included, while the shipped priors' own commands stay accepted; the compact masks train as the
whole planes did."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gan_transfer.families import limits
from gan_transfer.families.loader import resolve_family
from gan_transfer.prior import family_train as ft
from gan_transfer.prior.family_networks import BeliefNetwork

#: the shipped priors' training commands (gan_transfer/prior/pretrained/README.md): family, --n-train, the rest
SHIPPED = [("LavaCrossingS9N3", 300), ("LavaCrossingS9N2", 1000), ("SimpleCrossingS9N2", 1000)]


@pytest.mark.parametrize(("name", "n_train"), SHIPPED)
def test_the_shipped_priors_commands_are_accepted(name: str, n_train: int) -> None:
    family = resolve_family(name)
    estimate = limits.check_training_size(family, family.sizes, n_train, 50, 16, (32,), True, planner_runs=4,
                                          refine_runs=2, validation_runs=4)
    assert estimate <= limits.MEMORY_BUDGET
    ft.check_training_arguments(family, None, n_train, 50, 16, 2000, (32,), 6, 12, 128, 3e-3, 0, 4, 2, 4,
                                "planning_regret", 4, True)


def test_planner_runs_are_bounded_at_their_worst_case_before_any_work() -> None:
    family = resolve_family("LavaCrossingS9N2")
    with pytest.raises(ValueError, match=r"--planner-runs 100 \+ --refine-runs 100.*at most 1.25 GiB"):
        ft.check_training_arguments(family, None, 1000, 50, 16, 2000, (32,), 6, 12, 128, 3e-3, 0, 100, 100, 4,
                                    "planning_regret", 4, True)
    with pytest.raises(ValueError, match="at the worst case"):  # the case, validation masks through width 32
        limits.check_training_size(resolve_family("SimpleCrossingS9N3"), (9,), 10, 400, 1000, (16, 32), False)


def test_a_batch_of_compact_masks_is_the_planes_it_replaced() -> None:
    rng = np.random.default_rng(0)
    codes = rng.integers(0, 5, size=(7, 81)).astype(np.uint8)
    truth = np.where(codes == 4, rng.integers(0, 3, size=codes.shape), codes).astype(np.uint8)
    class_of_code = np.array([0, 1, 1, 0, 0], dtype=np.int64)
    masks = ft._masks(codes, truth, class_of_code, 4, 9, 5)
    assert masks.codes.dtype == torch.uint8 and masks.targets.dtype == torch.int8
    whole = torch.nn.functional.one_hot(torch.from_numpy(codes.astype(np.int64)), 5).to(torch.float32)
    whole = whole.reshape(7, 9, 9, 5).permute(0, 3, 1, 2).contiguous()
    idx = torch.tensor([5, 0, 3])
    assert torch.equal(masks.planes(idx), whole[idx])
    target = np.where(codes == 4, class_of_code[truth], -100).reshape(7, 9, 9)
    assert torch.equal(masks.target(idx), torch.from_numpy(target)[idx])


def test_the_validation_log_loss_in_chunks_is_the_one_of_one_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    codes = rng.integers(0, 5, size=(50, 81)).astype(np.uint8)
    truth = np.where(codes == 4, rng.integers(0, 3, size=codes.shape), codes).astype(np.uint8)
    masks = ft._masks(codes, truth, np.array([0, 1, 1, 0, 0]), 4, 9, 5)
    torch.manual_seed(0)
    net = BeliefNetwork(5, 2, 8, 1).eval()
    whole = ft._log_loss(net, [masks])
    monkeypatch.setattr(limits, "VALIDATION_CHUNK_BYTES", 81 * 16 * 8 * 7)  # 7 masks a chunk
    assert limits.validation_chunk(81, 8) == 7
    assert ft._log_loss(net, [masks]) == pytest.approx(whole, rel=1e-6)
