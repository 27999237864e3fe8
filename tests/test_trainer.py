"""The neural priors' one training loop: its contract, and the three priors' numbers pinned to reference hashes."""

from __future__ import annotations

import functools
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from gan_transfer.prior import trainer as trainer_module
from gan_transfer.prior.policy_gan import PolicyGAN, load_prior
from gan_transfer.prior.trainer import Trainer, TrainingResult, TrainingTask

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@functools.cache
def _identity_script():
    spec = importlib.util.spec_from_file_location("check_trainer_identity",
                                                  ROOT / "benchmarks" / "check_trainer_identity.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


class RecordingWriter:
    def __init__(self) -> None:
        self.points: list[tuple[str, float, int]] = []

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        self.points.append((tag, scalar_value, global_step))


class ToyTask(TrainingTask):
    """A linear model; each step returns the given losses in turn (cycling), and records what happened."""

    label = "toy prior"
    keys = ("loss", "diag")
    loss_keys = ("loss",)
    unit_keys = ("extra",)

    def __init__(self, losses=(1.0, 2.0, 3.0), per_unit: int = 3) -> None:
        super().__init__(prior=None)
        self.net = nn.Linear(2, 1)
        self.net.eval()
        self.losses = list(losses)
        self.per_unit = per_unit
        self.steps = 0
        self.events: list[str] = []
        self.modes: list[bool] = []

    def modules(self):
        return (self.net,)

    def batches(self):
        return range(self.per_unit)

    def step(self, batch):
        self.modes.append(self.net.training)
        value = self.losses[self.steps % len(self.losses)]
        self.steps += 1
        return [value, float("nan")]  # a NaN diagnostic is logged, never an error

    def end_unit(self, means):
        return [means["loss"] * 10.0]

    def save(self, path):
        self.events.append(f"save {path}")
        return (Path(f"{path}.safetensors"), Path(f"{path}.json"))


def test_epoch_means_and_unit_scalars() -> None:
    task = ToyTask(losses=(1.0, 2.0, 3.0), per_unit=3)
    result = Trainer(4, "epoch").run(task)
    assert result.history["loss"] == [2.0] * 4
    assert result.history["extra"] == [20.0] * 4
    assert all(np.isnan(result.history["diag"]))
    assert list(result.history) == ["loss", "diag", "extra"]
    assert (result.units_done, result.steps_done, result.stopped_early) == (4, 12, False)
    assert all(task.modes) and not task.net.training  # train mode in the loop, eval mode after


@pytest.mark.parametrize("units, logged", [(7, [0, 3, 6]), (8, [0, 3, 6, 7]), (1, [0])])
def test_logs_every_n_units_and_the_last(units: int, logged: list[int]) -> None:
    writer = RecordingWriter()
    Trainer(units, "step", log_every=3, writer=writer).run(ToyTask(per_unit=1))
    steps = sorted({s for _, _, s in writer.points})
    assert steps == logged
    tags = {t for t, _, _ in writer.points}
    assert tags == {"prior/loss", "prior/extra"}  # the NaN diagnostic is not written


def test_checkpoint_at_the_end_after_finish() -> None:
    task = ToyTask()
    seen: list[TrainingResult] = []

    def finish(result: TrainingResult) -> None:
        task.events.append(f"finish after {result.units_done} units")
        seen.append(result)

    result = Trainer(2, "epoch", checkpoint="out/stem").run(task, finish)
    assert task.events == ["finish after 2 units", "save out/stem"]
    assert result.checkpoint == (Path("out/stem.safetensors"), Path("out/stem.json"))
    assert seen[0] is result
    assert Trainer(2, "epoch").run(ToyTask()).checkpoint is None


def test_max_seconds_stops_before_the_next_unit(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = iter(range(1000))  # every reading one second later
    monkeypatch.setattr(trainer_module.time, "perf_counter", lambda: float(next(clock)))
    task = ToyTask(per_unit=1)
    result = Trainer(100, "step", max_seconds=2.5, checkpoint="stem").run(task)
    # t0 = 0; the checks before units 1, 2, 3 read 1, 2, 3 s: the third exceeds 2.5 s
    assert (result.units_done, result.stopped_early, task.steps) == (2, True, 2)
    assert len(result.history["loss"]) == 2
    assert task.events == ["save stem"]  # the units done are kept and saved


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_loss_is_an_error_naming_the_prior(bad: float) -> None:
    task = ToyTask(losses=(1.0, 1.0, 1.0, 1.0, bad), per_unit=3)
    finished = []
    with pytest.raises(ValueError, match=r"toy prior training diverged: loss is (nan|inf) at epoch 2, step 2"):
        Trainer(5, "epoch", checkpoint="stem").run(task, finished.append)
    assert not finished and task.events == []  # no finish, no checkpoint
    assert not task.net.training


def test_a_unit_without_batches_is_an_error() -> None:
    with pytest.raises(ValueError, match="toy prior: epoch 1 has no batch"):
        Trainer(1, "epoch").run(ToyTask(per_unit=0))


@pytest.mark.parametrize("kwargs, message", [
    ({"units": 0}, "units is 0"), ({"units": 2, "unit": "minute"}, "unit is 'minute'"),
    ({"units": 2, "log_every": 0}, "log_every is 0"), ({"units": 2, "max_seconds": -1.0}, "max_seconds is -1.0"),
    ({"units": 2, "max_seconds": float("nan")}, "max_seconds is nan"),
    ({"units": 2, "log_dir": "x", "writer": RecordingWriter()}, "log_dir or writer"),
])
def test_bad_settings(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Trainer(**kwargs)


def _tiny_tables(n: int = 40) -> np.ndarray:
    return np.random.default_rng(0).uniform(0.0, 0.9, (n, 16, 4))


def test_a_real_prior_diverging_names_it() -> None:
    prior = PolicyGAN(size=4, generator_hidden=(8,), discriminator_hidden=(8,), z_dim=4)
    with pytest.raises(ValueError, match=r"Policy GAN training diverged: g_loss is nan at epoch 1, step 1"):
        prior.fit(_tiny_tables(), epochs=2, batch_size=16, learning_rate=1e30)


def test_fit_checkpoint_holds_the_training_record(tmp_path: Path) -> None:
    prior = PolicyGAN(size=4, generator_hidden=(8,), discriminator_hidden=(8,), z_dim=4)
    prior.fit(_tiny_tables(), epochs=2, batch_size=16, checkpoint=tmp_path / "toy", command="toy command")
    meta = json.loads((tmp_path / "toy.json").read_text())
    assert meta["training"]["command"] == "toy command" and meta["training"]["epochs"] == 2
    loaded = load_prior(tmp_path / "toy")
    for name, t in prior.to_tensors().items():
        assert torch.equal(loaded.to_tensors()[name], t), name


@pytest.mark.parametrize("name", ["policy_gan", "conditional", "grid"])
def test_short_runs_match_the_reference_values(name: str) -> None:
    """Each prior's tensors and loss log after a short seeded run, within float32 kernels' rounding of the record."""
    script = _identity_script()
    found = script.compute((name,), values=True)
    assert script.value_differences(found, {name: script.load_values()[name]}) == []


def test_value_differences_name_what_changed() -> None:
    script = _identity_script()
    reference = {"grid": {"tensor:w": np.ones(3, np.float32), "history:d_loss": np.array([0.5, 0.25])}}
    close = {"grid": {"tensor:w": np.ones(3, np.float32) * (1 + 1e-6), "history:d_loss": np.array([0.5, 0.25])}}
    assert script.value_differences(close, reference) == []
    changed = {"grid": {"tensor:w": np.array([1, 1, 1.01], np.float32), "history:d_loss": np.array([0.5])}}
    assert script.value_differences(changed, reference) == [
        "grid: history:d_loss has shape (1,), the reference (2,)",
        "grid: tensor:w differs beyond rtol 0.0001, atol 1e-05 (largest 0.01)"]


def test_hash_differences_name_what_changed() -> None:
    script = _identity_script()
    reference = json.loads((ROOT / "tests" / "data" / "trainer_hashes.json").read_text())
    changed = json.loads(json.dumps(reference))
    first = sorted(changed["grid"]["tensors"])[0]
    changed["grid"]["tensors"][first] = "0" * 64
    changed["conditional"]["history"] = "0" * 64
    assert script.differences(changed, reference) == ["conditional: history differs", f"grid: tensor {first} differs"]
