"""What one agent load reads is bounded by its class before the tensor member is opened: a zip declaring a tensor its
agent never stores, or one larger than its spaces and prior imply, is refused from ``agent.json`` alone (a 500 MB
family agent zip used to be read, and copied, before its clear error: a 1.79 GB peak).

The zips here declare large tensors but hold small members: the refusal must come before any of it is read.
"""

from __future__ import annotations

import json
import re
import struct
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

from gan_transfer import GANQLearning, QLearning
from gan_transfer.agents import serialization as ser
from gan_transfer.families.registration import register_envs

#: 500 MB of float32
BIG = 125_000_000


def craft(source: Path, out: Path, edit: dict[str, list[int] | None], data_bytes: int | None = None) -> Path:
    """A copy of ``source`` whose agent.json declares the tensors of ``edit`` (name -> float32 shape, ``None``:
    remove it), and whose tensor member is a consistent safetensors file with ``data_bytes`` zero bytes of data
    (default: 16, a member far smaller than what is declared)."""
    with zipfile.ZipFile(source) as z:
        document = json.loads(z.read(ser.JSON_MEMBER))
    specs = [t for t in document["tensors"] if t["name"] not in edit]
    specs += [{"name": n, "dtype": "float32", "shape": s} for n, s in edit.items() if s is not None]
    document["tensors"] = specs
    header, offset = {}, 0
    for t in specs:
        n = ser.TensorSpec(t["name"], t["dtype"], tuple(t["shape"])).nbytes
        header[t["name"]] = {"dtype": ser.DTYPES[t["dtype"]][0], "shape": t["shape"], "data_offsets": [offset,
                                                                                                        offset + n]}
        offset += n
    head = json.dumps(header).encode()
    size = 16 if data_bytes is None else data_bytes
    with zipfile.ZipFile(out, "w") as z:
        z.writestr(ser.JSON_MEMBER, json.dumps(document), zipfile.ZIP_DEFLATED)
        with z.open(zipfile.ZipInfo(ser.TENSORS_MEMBER), "w", force_zip64=True) as fh:
            fh.write(struct.pack("<Q", len(head)) + head)
            chunk = bytes(1 << 20)
            for start in range(0, size, len(chunk)):
                fh.write(chunk[:min(len(chunk), size - start)])
    return out


@pytest.fixture(scope="module")
def zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bounded_zips")
    register_envs()
    family = GANQLearning(gym.make("gan_transfer/SimpleCrossingS9N2-v0", layout_seed=0), prior="conditional", seed=0)
    family.save(folder / "family.zip")
    QLearning(gym.make("FrozenLake-v1"), seed=0).save(folder / "q.zip")
    return {"family": folder / "family.zip", "q": folder / "q.zip"}


def _prior_tensor(path: Path) -> tuple[str, list[int]]:
    with zipfile.ZipFile(path) as z:
        document = json.loads(z.read(ser.JSON_MEMBER))
    spec = next(t for t in document["tensors"] if t["name"].startswith("extra.prior."))
    return spec["name"], spec["shape"]


def test_a_family_agents_oversized_prior_tensor_is_refused_before_reading(zips: dict[str, Path],
                                                                           tmp_path: Path) -> None:
    name, shape = _prior_tensor(zips["family"])
    path = craft(zips["family"], tmp_path / "big_prior.zip", {name: [BIG]})
    with pytest.raises(ValueError, match=rf"tensor '{name}' is float32 \[{BIG}\]; a family GANQLearning agent stores "
                                         rf"it as float32 {re.escape(str(shape))}"):
        GANQLearning.load(path)


@pytest.mark.parametrize(("extra", "message"), [
    ({"extra.prior.junk": [BIG]}, "is not one a family GANQLearning agent stores"),
    ({"extra.family.knowledge": [BIG]}, "stores at most 324 under 'extra.family'"),
    ({"extra.conditional.x": [4]}, "is not one a family GANQLearning agent stores"),
    ({"extra.l2_target": [BIG]}, "stores it as float64"),
])
def test_a_family_agents_extra_tensors_are_its_own(extra: dict, message: str, zips: dict[str, Path],
                                                   tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=message):
        GANQLearning.load(craft(zips["family"], tmp_path / "extra.zip", extra))


@pytest.mark.parametrize(("extra", "message"), [
    ({"extra.junk": [BIG]}, "'extra.junk' is not one a QLearning agent stores"),
    ({"extra.prior.x": [4]}, "is not one a QLearning agent stores"),
    ({"extra.ucb_counts": [16, 4]}, "is float32 \\[16, 4\\]; a QLearning agent stores it as int64 \\[16, 4\\]"),
])
def test_a_q_agents_extra_tensors_are_its_tables(extra: dict, message: str, zips: dict[str, Path],
                                                 tmp_path: Path) -> None:
    path = craft(zips["q"], tmp_path / "extra.zip", extra)
    with pytest.raises(ValueError, match=message):
        QLearning.load(path)


def test_a_tensor_member_larger_than_declared_is_refused_before_reading(zips: dict[str, Path],
                                                                        tmp_path: Path) -> None:
    path = craft(zips["q"], tmp_path / "long.zip", {}, data_bytes=ser.MAX_HEADER_BYTES + (1 << 20))
    with pytest.raises(ValueError, match="tensors.safetensors declares .* bytes; agent.json's tensors take 512 bytes"):
        QLearning.load(path)


def test_the_agents_own_zips_still_load(zips: dict[str, Path]) -> None:
    assert GANQLearning.load(zips["family"]).q_table.shape == (324, 3)
    assert QLearning.load(zips["q"]).q_table.shape == (16, 4)


@pytest.fixture(scope="module")
def lake_zips(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A FrozenLake GANQLearning agent saved with each shipped prior (the conditional ones with their query)."""
    folder = tmp_path_factory.mktemp("lake_zips")
    out = {}
    for prior in ("default", "conditional", "conditional_4x4"):
        env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=0)
        GANQLearning(env, prior=prior, seed=0).save(folder / f"{prior}.zip")
        out[prior] = folder / f"{prior}.zip"
    return out


def _prior_tensors(path: Path) -> dict[str, list[int]]:
    with zipfile.ZipFile(path) as z:
        document = json.loads(z.read(ser.JSON_MEMBER))
    return {t["name"]: t["shape"] for t in document["tensors"] if t["name"].startswith("extra.prior.")}


@pytest.mark.parametrize("prior", ["default", "conditional", "conditional_4x4"])
def test_a_lake_agents_prior_tensor_beyond_its_architecture_is_refused_before_reading(
        prior: str, lake_zips: dict[str, Path], tmp_path: Path) -> None:
    weights = {n: s for n, s in _prior_tensors(lake_zips[prior]).items() if n.endswith(".weight")}
    name, shape = next(iter(weights.items()))
    path = craft(lake_zips[prior], tmp_path / "big.zip", {name: [BIG]})
    with pytest.raises(ValueError, match=rf"tensor '{re.escape(name)}' is float32 \[{BIG}\]; a GANQLearning agent "
                                         rf"with this prior stores it as float32 {re.escape(str(shape))}"):
        GANQLearning.load(path)


@pytest.mark.parametrize(("extra", "message"), [
    ({"extra.prior.junk": [BIG]}, "'extra.prior.junk' is not one a GANQLearning agent with this prior stores"),
    ({"extra.prior.train_map_ids": [2_000_000, 16]}, "stores at most 16,777,216 under 'extra.prior'"),
    ({"extra.conditional.proposal": [1_000_000, 4]},
     r"'extra.conditional.proposal' is float32 \[1000000, 4\]; a GANQLearning agent with this prior stores it as "
     r"float64 \[16, 4\]"),
])
def test_a_lake_agents_other_tensors_are_bounded_by_its_prior_and_table(extra: dict, message: str,
                                                                        lake_zips: dict[str, Path],
                                                                        tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=message):
        GANQLearning.load(craft(lake_zips["conditional_4x4"], tmp_path / "extra.zip", extra))


def _with_architecture(source: Path, out: Path, generator_hidden: list[int]) -> Path:
    with zipfile.ZipFile(source) as z:
        document = json.loads(z.read(ser.JSON_MEMBER))
        blob = z.read(ser.TENSORS_MEMBER)
    document["attributes"]["_prior_metadata"]["architecture"]["generator_hidden"] = generator_hidden
    with zipfile.ZipFile(out, "w") as z:
        z.writestr(ser.JSON_MEMBER, json.dumps(document), zipfile.ZIP_DEFLATED)
        z.writestr(ser.TENSORS_MEMBER, blob, zipfile.ZIP_STORED)
    return out


def test_a_lake_agents_edited_architecture_is_its_tensors_bound(lake_zips: dict[str, Path], tmp_path: Path) -> None:
    """The architecture the metadata declares decides each tensor's shape (its own caps bound it): a wider one no
    longer fits the stored tensors, and one over the caps is refused as metadata, both before the tensors are read."""
    wider = _with_architecture(lake_zips["default"], tmp_path / "wider.zip", [2048, 512, 1024])
    with pytest.raises(ValueError, match=r"'extra.prior.generator.net.0.weight' is float32 \[256, 100\]; a "
                                         r"GANQLearning agent with this prior stores it as float32 \[2048, 100\]"):
        GANQLearning.load(wider)
    huge = _with_architecture(lake_zips["default"], tmp_path / "huge.zip", [10**6] * 3)
    with pytest.raises(ValueError, match="the prior's metadata"):
        GANQLearning.load(huge)


def test_the_lake_agents_own_zips_still_load(lake_zips: dict[str, Path]) -> None:
    for path in lake_zips.values():
        assert GANQLearning.load(path).q_table.shape == (16, 4)
