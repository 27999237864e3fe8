"""A layout prior with a NaN or infinite weight is refused where it is loaded, naming the file: the families
benchmark's pre-work check fails (it used to pass, and the prior row failed after the other rows ran), and so do
``load_family_prior`` and an agent zip's stored prior."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gan_transfer.cli import main
from gan_transfer.families.loader import load_family_file
from gan_transfer.prior.family_prior import load_family_prior

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_PRIOR = REPO / "examples" / "family_ClusteredLake"
FAMILY_FILE = ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
               "class {name}(FrozenLakeFamily):\n    name = {name!r}\n")


def _family_with_prior(folder: Path, name: str, value: float | None) -> str:
    """A FrozenLake family file in ``folder`` with the example's prior beside it, one weight set to ``value``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name.lower()}.py").write_text(FAMILY_FILE.format(name=name))
    prior = load_family_prior(EXAMPLE_PRIOR)
    spec = f"{folder / name.lower()}.py:{name}"
    prior.metadata["family"] = name
    prior.metadata["family_describe"] = load_family_file(spec).describe()  # relabelled: the family's identity
    if value is not None:
        weight = next(t for t in prior.network.state_dict().values() if t.is_floating_point())
        weight.view(-1)[3] = value
    prior.save(folder / f"family_{name}")
    return spec


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
def test_load_refuses_a_non_finite_weight_naming_the_file(value: float, tmp_path: Path) -> None:
    _family_with_prior(tmp_path, "BadLake", value)
    stem = tmp_path / "family_BadLake"
    with pytest.raises(ValueError, match=f"{stem}.safetensors: tensor .* holds NaN or infinite values"):
        load_family_prior(stem)


def test_the_benchmark_refuses_a_nan_prior_before_any_row_runs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from gan_transfer.benchmark.families import resolve_family, resolved_rows

    good = _family_with_prior(tmp_path / "good", "GoodLake", None)  # the same setup, finite: the check passes
    assert resolved_rows(resolve_family(good), 4, 20, ["prior"])["prior"].prior_sha256
    spec = _family_with_prior(tmp_path / "bad", "NanLake", float("nan"))
    out = tmp_path / "out"
    rc = main(["benchmark", "--preset", "families", "--family", spec, "--sizes", "4", "--methods", "vanilla,prior",
               "--n-maps", "1", "--seeds", "1", "--timesteps", "20", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert f"row 'prior': {tmp_path / 'bad' / 'family_NanLake'}.safetensors: tensor" in err
    assert not out.exists()  # no row ran: the family's folder was never made


def test_an_agents_stored_prior_with_a_nan_weight_is_refused() -> None:
    from gan_transfer.agents.family_conditional import prior_from_tensors, prior_tensors

    prior = load_family_prior(EXAMPLE_PRIOR)
    tensors = prior_tensors(prior)
    name = next(k for k, t in tensors.items() if t.is_floating_point())
    tensors[name].view(-1)[0] = torch.nan
    with pytest.raises(ValueError, match=f"agent.zip: tensor '{name}' of the layout prior holds NaN"):
        prior_from_tensors(tensors, prior.metadata, "agent.zip")
