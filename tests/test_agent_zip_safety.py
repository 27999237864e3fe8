"""Agent zips that cannot be hijacked: payloads run nothing, bombs allocate nothing, errors say what is wrong.

Every crafted file is made here: payloads that would create a marker file if they ran, zip and
tensor bombs, truncated and deeply nested files, zips of the other class, and SB3's own pickled
format (this package's older zips), which loads only when the caller says it trusts the file.
"""

from __future__ import annotations

import base64
import io
import json
import math
import pathlib
import pickle
import struct
import subprocess
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from peak_memory import PEAK_KB
from safetensors.torch import save as save_safetensors
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import ConstantSchedule, LinearSchedule

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning
from gan_transfer.agents import serialization as ser
from gan_transfer.envs import all_valid_maps
from gan_transfer.envs.model import optimal_q_tables
from gan_transfer.prior import PolicyGAN
from gan_transfer.prior.mixture import MixturePrior

JSON, TENSORS = ser.JSON_MEMBER, ser.TENSORS_MEMBER


def make_env(**kwargs) -> gym.Env:
    kwargs.setdefault("map_seed", 3)
    return gym.make("RandomisedFrozenLake-v0", **kwargs)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tables() -> np.ndarray:
    return optimal_q_tables(all_valid_maps(4)[:40], gamma=0.95)


@pytest.fixture(scope="module")
def tiny_gan(tables) -> PolicyGAN:
    return PolicyGAN(size=4, generator_hidden=(16,), discriminator_hidden=(16,), z_dim=4).fit(
        tables, epochs=2, batch_size=16, seed=0
    )


@pytest.fixture(scope="module")
def zips(tmp_path_factory, tiny_gan) -> dict[str, pathlib.Path]:
    """A QLearning zip and a GANQLearning zip (with the L2 baseline on, so it has two kinds of extra tensors)."""
    folder = tmp_path_factory.mktemp("zips")
    q = QLearning(make_env(), seed=0).learn(1500)
    q.save(folder / "q.zip")
    g = GANQLearning(make_env(), prior=tiny_gan, prior_warmup_episodes=0, l2_target="prior", seed=0).learn(800)
    g.save(folder / "gan.zip")
    return {"q": folder / "q.zip", "gan": folder / "gan.zip"}


# ----------------------------------------------------------------------------- crafting files


def members(path: pathlib.Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def write_zip(path: pathlib.Path, content: dict[str, bytes], compress: int = zipfile.ZIP_STORED) -> pathlib.Path:
    with zipfile.ZipFile(path, "w", compression=compress) as zf:
        for name, data in content.items():
            zf.writestr(name, data)
    return path


def edited(src: pathlib.Path, dst: pathlib.Path, edit) -> pathlib.Path:
    """A copy of ``src`` whose ``agent.json`` went through ``edit(document)``."""
    content = members(src)
    document = json.loads(content[JSON])
    edit(document)
    content[JSON] = json.dumps(document).encode()
    return write_zip(dst, content)


def safetensors_blob(header: dict, data: bytes = b"") -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


class TouchOnUnpickle:
    """Unpickling this creates ``path``: the stand-in for arbitrary code."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = pathlib.Path(path)

    def __reduce__(self):
        return (pathlib.Path.touch, (self.path,))


def sb3_serialized(marker: pathlib.Path) -> dict[str, str]:
    """An SB3 ``":serialized:"`` JSON field holding the payload (what SB3's loader cloudpickle-loads)."""
    return {":type:": "<class 'gymnasium.spaces.discrete.Discrete'>",
            ":serialized:": base64.b64encode(pickle.dumps(TouchOnUnpickle(marker))).decode()}


def legacy_zip(model: QLearning, path: pathlib.Path) -> pathlib.Path:
    """The model in SB3's own pickled zip format (how this package saved agents before)."""
    BaseAlgorithm.save(model, path)
    return path


# ----------------------------------------------------------------------------- round trips


def test_the_format_is_two_plain_members(zips):
    with zipfile.ZipFile(zips["gan"]) as zf:
        assert sorted(zf.namelist()) == sorted([JSON, TENSORS])
        document = json.loads(zf.read(JSON))
    assert document["format"] == ser.FORMAT and document["algorithm"] == "GANQLearning"
    assert document["observation_space"] == {"type": "Discrete", "n": 16, "start": 0}
    assert document["learning_rate"] == 0.1
    assert document["tensors"][0] == {"name": "q_table", "dtype": "float64", "shape": [16, 4]}
    assert "extra.l2_target" in [t["name"] for t in document["tensors"]]
    assert ":serialized:" not in json.dumps(document)


def test_round_trip_restores_table_hyperparameters_and_learning_continues_identically(tmp_path):
    lr = LinearSchedule(0.5, 0.05, 0.8)
    model = QLearning(make_env(), learning_rate=lr, gamma=0.9, exploration_fraction=0.3, failure_penalty=0.01,
                      stats_window_size=20, seed=4).learn(2000)
    model.save(tmp_path / "agent")  # ".zip" appended, as SB3 does
    loaded = QLearning.load(tmp_path / "agent", env=make_env())
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert loaded.hyperparameters() == model.hyperparameters()
    assert isinstance(loaded.learning_rate, LinearSchedule)
    assert [loaded.lr_schedule(p) for p in (1.0, 0.5, 0.0)] == [model.lr_schedule(p) for p in (1.0, 0.5, 0.0)]
    assert (loaded.num_timesteps, loaded._episodes_seen, loaded.exploration_rate) == (
        model.num_timesteps, model._episodes_seen, model.exploration_rate)
    assert list(loaded.ep_success_buffer) == list(model.ep_success_buffer)
    assert loaded.ep_info_buffer.maxlen == 20
    assert loaded._rng.bit_generator.state == model._rng.bit_generator.state
    # the same env stream from here on: the loaded agent continues exactly as the saved one does
    model.set_env(make_env())
    for agent in (model, loaded):
        agent.env.seed(123)
        agent.learn(1500, reset_num_timesteps=False)
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert loaded.num_timesteps == model.num_timesteps == 3500


def test_file_objects_and_set_parameters(tmp_path, zips):
    model = QLearning.load(zips["q"])
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    again = QLearning.load(buffer)
    np.testing.assert_array_equal(again.q_table, model.q_table)
    fresh = QLearning(make_env(), seed=9)
    fresh.set_parameters(zips["q"])
    np.testing.assert_array_equal(fresh.q_table, model.q_table)
    assert np.shares_memory(fresh.q_table, fresh.policy.q_table_tensor.numpy())
    fresh.set_parameters(model.get_parameters())
    with pytest.raises(ValueError, match="extra tensors differ"):
        fresh.set_parameters(zips["gan"])  # a GAN zip holds a prior this agent has not


def test_identical_agents_give_identical_files(tmp_path):
    a = QLearning(make_env(), seed=1).learn(500)
    a.save(tmp_path / "a.zip")
    QLearning.load(tmp_path / "a.zip").save(tmp_path / "b.zip")
    assert members(tmp_path / "a.zip")[TENSORS] == members(tmp_path / "b.zip")[TENSORS]


@pytest.mark.parametrize("kind", ["policy_gan", "conditional", "mixture"])
def test_every_prior_travels_as_tensors(kind, tmp_path, tiny_gan, tables):
    if kind == "policy_gan":
        prior = tiny_gan
    elif kind == "conditional":
        prior = "conditional"  # the shipped experience-conditioned prior
    else:
        prior = MixturePrior(size=4, n_components=2).fit(tables, seed=0)
    model = GANQLearning(make_env(), prior=prior, prior_update="pair", prior_warmup_episodes=0, seed=0).learn(600)
    model.save(tmp_path / "agent.zip")
    loaded = GANQLearning.load(tmp_path / "agent.zip", env=make_env())
    assert type(loaded.prior) is type(model.prior) and loaded.conditional == model.conditional
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    for name, tensor in model.prior.to_tensors().items():
        assert th.equal(loaded.prior.to_tensors()[name], tensor), name
    assert loaded.hyperparameters() == model.hyperparameters()
    loaded.learn(300)
    assert loaded.num_timesteps == 300 and np.all(np.isfinite(loaded.q_table))


def test_an_undeclared_learning_rate_callable_is_refused_at_save(tmp_path):
    model = QLearning(make_env(), learning_rate=lambda progress: 0.1 * progress + 0.01)
    with pytest.raises(ValueError, match="cannot store the learning_rate.*LinearSchedule"):
        model.save(tmp_path / "agent.zip")
    assert not (tmp_path / "agent.zip").exists()
    QLearning(make_env(), learning_rate=ConstantSchedule(0.2)).save(tmp_path / "constant.zip")
    assert QLearning.load(tmp_path / "constant.zip").lr_schedule(0.3) == 0.2


def test_an_attribute_without_json_form_is_never_dropped_silently(tmp_path):
    model = QLearning(make_env())
    model.notes = object()
    with pytest.raises(ValueError, match="attribute 'notes'"):
        model.save(tmp_path / "agent.zip")
    model.save(tmp_path / "agent.zip", exclude=["notes"])
    assert not hasattr(QLearning.load(tmp_path / "agent.zip"), "notes")


def test_sb3_load_options(zips, capsys):
    loaded = QLearning.load(zips["q"], custom_objects={"learning_rate": 0.05}, print_system_info=True)
    assert loaded.learning_rate == 0.05 and loaded.lr_schedule(1.0) == 0.05
    assert "SAVED MODEL SYSTEM INFO" in capsys.readouterr().out
    assert QLearning.load(zips["q"], gamma=0.5).gamma == 0.5
    with pytest.raises(ValueError, match="gamma is 5.0"):
        QLearning.load(zips["q"], gamma=5.0)
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        QLearning.load(zips["q"], env=make_env(size=5, map_seed=0))


# ----------------------------------------------------------------------------- the wrong class


def test_a_zip_of_the_other_class_names_the_class_it_holds(zips):
    with pytest.raises(ValueError, match="holds a GANQLearning agent.*GANQLearning.load"):
        QLearning.load(zips["gan"])
    with pytest.raises(ValueError, match="holds a QLearning agent.*QLearning.load"):
        GANQLearning.load(zips["q"])


# ----------------------------------------------------------------------------- payloads


def _payload_zips(zips, tmp_path, marker) -> dict[str, pathlib.Path]:
    payload = sb3_serialized(marker)
    pickled = pickle.dumps(TouchOnUnpickle(marker))
    torch_pickled = io.BytesIO()
    th.save({"q_table_tensor": TouchOnUnpickle(marker)}, torch_pickled)
    crafted: dict[str, pathlib.Path] = {}

    def json_field(name, where):
        def edit(doc):
            if where == "attributes":
                doc["attributes"][name] = payload
            elif where == "prior":
                doc["attributes"]["_prior_metadata"]["architecture"][name] = payload
            else:
                doc[name] = payload
        crafted[f"{where}:{name}"] = edited(zips["gan"], tmp_path / f"{where}_{name}.zip", edit)

    for name in ("observation_space", "action_space", "learning_rate", "policy", "system_info", "tensors"):
        json_field(name, "top")
    for name in ("gamma", "_rng_state", "ep_info_buffer", "_last_obs", "search_result", "_prior_metadata"):
        json_field(name, "attributes")
    json_field("generator_hidden", "prior")
    base = members(zips["gan"])
    crafted["pickle as tensors"] = write_zip(tmp_path / "pickle_tensors.zip", {**base, TENSORS: pickled})
    crafted["torch.save as tensors"] = write_zip(tmp_path / "torch_tensors.zip",
                                                 {**base, TENSORS: torch_pickled.getvalue()})
    crafted["pickle as json"] = write_zip(tmp_path / "pickle_json.zip", {**base, JSON: pickled})
    legacy_data = json.dumps({"observation_space": payload, "action_space": payload}).encode()
    crafted["extra data member"] = write_zip(tmp_path / "extra_data.zip", {**base, "data": legacy_data})
    pth = torch_pickled.getvalue()
    crafted["extra .pth member"] = write_zip(tmp_path / "extra_pth.zip", {**base, "policy.pth": pth})
    crafted["sb3 layout"] = write_zip(tmp_path / "sb3.zip", {"data": legacy_data, "policy.pth": pth})
    return crafted


def test_a_payload_in_any_field_runs_nothing_and_is_a_clear_error(zips, tmp_path):
    marker = tmp_path / "pwned"
    crafted = _payload_zips(zips, tmp_path, marker)
    assert len(crafted) == 19
    for label, path in crafted.items():
        for load in (GANQLearning.load, QLearning.load, GANQLearning(make_env(), prior="default").set_parameters):
            with pytest.raises(ValueError) as err:
                load(path)
            assert str(err.value), label
            assert not marker.exists(), f"{label}: the payload ran"
    # the messages say what was refused
    for label in ("top:observation_space", "attributes:gamma", "prior:generator_hidden"):
        with pytest.raises(ValueError, match="':serialized:' field"):
            GANQLearning.load(crafted[label])
    with pytest.raises(ValueError, match="members"):
        GANQLearning.load(crafted["extra data member"])
    with pytest.raises(ValueError, match="not a zip file"):
        GANQLearning.load(io.BytesIO(pickle.dumps(TouchOnUnpickle(marker))))  # a bare pickle
    assert not marker.exists()


def test_the_payloads_are_live(zips, tmp_path):
    """The same payload does run through SB3's reader: the refusals above are not vacuous."""
    marker = tmp_path / "pwned"
    model = QLearning(make_env(), seed=0)
    path = legacy_zip(model, tmp_path / "legacy.zip")
    content = members(path)
    data = json.loads(content["data"])
    data["observation_space"] = sb3_serialized(marker)
    content["data"] = json.dumps(data).encode()
    write_zip(path, content)
    with pytest.raises(ValueError, match="trust_pickled_data=True"):
        QLearning.load(path)
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017  (the payload replaced the space: anything may follow)
        QLearning.load(path, trust_pickled_data=True)
    assert marker.exists()


# ----------------------------------------------------------------------------- SB3's pickled format: opt-in


def test_older_pickled_zips_load_only_when_trusted(tmp_path, tiny_gan):
    q = QLearning(make_env(), seed=0).learn(800)
    g = GANQLearning(make_env(), prior=tiny_gan, prior_warmup_episodes=0, seed=0).learn(800)
    q_path, g_path = legacy_zip(q, tmp_path / "q_old.zip"), legacy_zip(g, tmp_path / "g_old.zip")
    for cls, path in ((QLearning, q_path), (GANQLearning, g_path)):
        opt_in = rf"{cls.__name__}.load\(path, trust_pickled_data=True\)"
        with pytest.raises(ValueError, match=rf"pickled zip format.*{opt_in}"):
            cls.load(path)
        with pytest.raises(ValueError, match="trust_pickled_data=True"):
            cls(make_env(), **({"prior": tiny_gan} if cls is GANQLearning else {})).set_parameters(path)
    loaded = QLearning.load(q_path, env=make_env(), trust_pickled_data=True)
    np.testing.assert_array_equal(loaded.q_table, q.q_table)
    loaded.learn(200)
    gan = GANQLearning.load(g_path, env=make_env(), trust_pickled_data=True)
    np.testing.assert_array_equal(gan.q_table, g.q_table)
    np.testing.assert_array_equal(gan.prior.sample(2, seed=1), tiny_gan.sample(2, seed=1))
    gan.save(tmp_path / "converted.zip")  # and saving converts it to the safe format
    assert sorted(members(tmp_path / "converted.zip")) == sorted([JSON, TENSORS])
    with pytest.raises(ValueError, match="holds a GANQLearning agent"):
        QLearning.load(g_path, trust_pickled_data=True)


def test_errors_while_loading_reach_the_caller_as_value_errors(tmp_path, zips):
    """SB3's loader catches ValueError for a DQN retry and surfaced ``KeyError: 'policy.optimizer'``."""
    model = QLearning(make_env(), seed=0)
    model.q_table[0, 0] = math.nan  # behind the policy's back: only a crafted file gets here
    with pytest.raises(ValueError, match="NaN"):
        QLearning.load(legacy_zip(model, tmp_path / "nan_old.zip"), trust_pickled_data=True)
    content = members(zips["q"])
    header_len = struct.unpack("<Q", content[TENSORS][:8])[0]
    body = bytearray(content[TENSORS])
    body[8 + header_len: 8 + header_len + 8] = struct.pack("<d", math.nan)
    write_zip(tmp_path / "nan.zip", {**content, TENSORS: bytes(body)})
    with pytest.raises(ValueError, match="'q_table' contains NaN"):
        QLearning.load(tmp_path / "nan.zip")


# ----------------------------------------------------------------------------- malformed and oversized files


def _set_extra_shape(shape):
    def edit(doc):
        doc["tensors"][-1]["shape"] = shape
    return edit


def _set_space(n):
    def edit(doc):
        doc["observation_space"]["n"] = n
        doc["tensors"][0]["shape"] = [n, 4]
    return edit


def _bombs(zips, tmp_path) -> dict[str, tuple[pathlib.Path, str, type]]:
    """label -> (file, expected message, class to load it with)."""
    q, gan = zips["q"], zips["gan"]
    out: dict[str, tuple[pathlib.Path, str, type]] = {}

    def add(label, path, message, cls=GANQLearning):
        out[label] = (path, message, cls)

    add("extra tensor [1e5, 1e5, 4]", edited(gan, tmp_path / "b1.zip", _set_extra_shape([100000, 100000, 4])),
        "bytes of tensors, over the")
    add("n_states 1e9", edited(q, tmp_path / "b2.zip", _set_space(10**9)), "1000000000", QLearning)
    add("n_states 2e6", edited(q, tmp_path / "b2b.zip", _set_space(2 * 10**6)), "space has 2000000 elements",
        QLearning)

    def wide_prior(doc):
        doc["attributes"]["_prior_metadata"]["architecture"]["generator_hidden"] = [25000, 25000]
    add("prior generator_hidden [25000, 25000]", edited(gan, tmp_path / "b3.zip", wide_prior), "generator_hidden")
    base = members(q)
    add("safetensors header of 2**40 bytes",
        write_zip(tmp_path / "b4.zip", {**base, TENSORS: struct.pack("<Q", 2**40) + b"{}"}), "-byte header", QLearning)
    # a real zip bomb: 64 MB of JSON whitespace deflated into about 64 kB
    path = tmp_path / "b5.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr(TENSORS, base[TENSORS])
        info = zipfile.ZipInfo(JSON)
        info.compress_type = zipfile.ZIP_DEFLATED
        with zf.open(info, "w") as fh:
            chunk = b" " * (1 << 20)
            for _ in range(64):
                fh.write(chunk)
    assert path.stat().st_size < 1 << 20
    add("64 MB deflated agent.json", path, "over its", QLearning)
    # the tensors member deflated: a small file could expand into large tensors
    add("deflated tensors", write_zip(tmp_path / "b6.zip", base, compress=zipfile.ZIP_DEFLATED),
        "must be stored uncompressed", QLearning)
    # a central directory that lies about a member's size
    raw = bytearray(q.read_bytes())
    cd = raw.rfind(b"PK\x01\x02")
    raw[cd + 24: cd + 28] = struct.pack("<I", 0xFFFFFFF0)
    add("declared size 4 GB", _write(tmp_path / "b7.zip", bytes(raw)), "declares", QLearning)
    # a zip declaring thousands of members
    many = tmp_path / "b8.zip"
    with zipfile.ZipFile(many, "w") as zf:
        for i in range(5000):
            zf.writestr(f"m{i}", b"")
    add("5000 members", many, "declares 5000 members", QLearning)
    return out


def _write(path: pathlib.Path, data: bytes) -> pathlib.Path:
    path.write_bytes(data)
    return path


def test_bombs_are_refused_before_allocation(zips, tmp_path):
    for label, (path, message, cls) in _bombs(zips, tmp_path).items():
        with pytest.raises(ValueError, match=message):
            cls.load(path)
        assert label


@pytest.mark.slow
def test_refusing_a_bomb_raises_peak_memory_by_under_100_mb(zips, tmp_path):
    """Measured in a fresh process: ru_maxrss before and after refusing every bomb (after one real load)."""
    bombs = _bombs(zips, tmp_path)
    code = PEAK_KB + """
import resource, sys
import gymnasium as gym
import gan_transfer
from gan_transfer import GANQLearning, QLearning
classes = {"QLearning": QLearning, "GANQLearning": GANQLearning}
env = gym.make("RandomisedFrozenLake-v0", map_seed=3)
GANQLearning.load(sys.argv[1], env=env).learn(10)  # warm every code path a load and a learn take
before = _peak_kb()
for arg in sys.argv[2:]:
    name, path = arg.split("=", 1)
    try:
        classes[name].load(path)
    except ValueError:
        pass
    else:
        raise SystemExit("loaded " + path)
after = _peak_kb()
print(after - before)
"""
    args = [f"{cls.__name__}={path}" for path, _, cls in bombs.values()]
    out = subprocess.run([sys.executable, "-c", code, str(zips["gan"]), *args], capture_output=True, text=True,
                         timeout=300, env={"OMP_NUM_THREADS": "1", "PATH": ""}, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    grown_kb = int(out.stdout.strip().splitlines()[-1])
    assert grown_kb < 100 * 1024, f"refusing the bombs raised peak RSS by {grown_kb / 1024:.1f} MB"


def _header_mismatch(doc):
    doc["tensors"][0]["shape"] = [4, 16]


@pytest.mark.parametrize(
    ("label", "edit", "message"),
    [
        ("tensor shape differs from the header", _header_mismatch, "first tensor must be the Q-table"),
        ("unknown attribute", lambda d: d["attributes"].update(__class__="QLearning"), "does not save"),
        ("attribute of the wrong type", lambda d: d["attributes"].update(gamma="0.9"), "'gamma' is '0.9'"),
        ("gamma out of range", lambda d: d["attributes"].update(gamma=5.0), "gamma is 5.0"),
        ("learning rate out of range", lambda d: d.update(learning_rate=5.0), "learning_rate is 5.0"),
        ("undeclared schedule", lambda d: d.update(learning_rate={"schedule": "eval", "code": "1"}),
         "not a declared schedule"),
        ("bad generator state", lambda d: d["attributes"].update(_rng_state={"bit_generator": "PCG64"}),
         "not a valid generator state"),
        ("space with a start", lambda d: d["observation_space"].update(start=5), "starting at 0"),
        ("missing field", lambda d: d.pop("tensors"), "missing fields"),
        ("extra field", lambda d: d.update(hook="x"), "unexpected fields"),
        ("another format version", lambda d: d.update(format_version=99), "format version 99"),
        ("tensor declared twice", lambda d: d["tensors"].append(dict(d["tensors"][0])), "twice"),
        ("odd dtype", lambda d: d["tensors"][0].update(dtype="object"), "dtype 'object'"),
        ("negative count", lambda d: d["attributes"].update(num_timesteps=-5), "num_timesteps"),
    ],
)
def test_malformed_documents_are_clear_value_errors(zips, tmp_path, label, edit, message):
    path = edited(zips["q"], tmp_path / "bad.zip", edit)
    with pytest.raises(ValueError, match=message):
        QLearning.load(path)


def test_the_tensor_header_must_match_the_document(zips, tmp_path):
    base = members(zips["q"])
    q = th.zeros((16, 4), dtype=th.float64)
    variants = {
        "other shape": (save_safetensors({"q_table": th.zeros((32, 4), dtype=th.float64)}), "in the tensor file"),
        "other dtype": (save_safetensors({"q_table": q.float()}), "F32"),
        "other name": (save_safetensors({"table": q}), "do not match agent.json"),
        "extra tensor": (save_safetensors({"q_table": q, "hook": q.clone()}), "unexpected"),
        "gap in the data": (safetensors_blob({"q_table": {"dtype": "F64", "shape": [16, 4],
                                                         "data_offsets": [8, 520]}}, bytes(520)), "gap or an overlap"),
        "wrong span": (safetensors_blob({"q_table": {"dtype": "F64", "shape": [16, 4],
                                                    "data_offsets": [0, 500]}}, bytes(500)), "spans bytes"),
        "truncated data": (save_safetensors({"q_table": q})[:-100], "fill 512 bytes"),
        "not JSON header": (struct.pack("<Q", 5) + b"{abc}" + bytes(512), "not valid JSON"),
        "nested header": (safetensors_blob(json.loads("[" * 100 + "]" * 100)), "too deeply"),
        "8 bytes short": (b"\x01\x02", "no 8-byte header length"),
    }
    for label, (blob, message) in variants.items():
        path = write_zip(tmp_path / "t.zip", {**base, TENSORS: blob})
        with pytest.raises(ValueError, match=message):
            QLearning.load(path)
        assert label


def test_truncated_nested_and_non_zip_files(zips, tmp_path):
    raw = zips["q"].read_bytes()
    for cut in (10, len(raw) // 2, len(raw) - 30):
        with pytest.raises(ValueError, match="not a zip file|damaged|truncated"):
            QLearning.load(_write(tmp_path / "cut.zip", raw[:cut]))
    content = members(zips["q"])
    deep = "[" * 100_000 + "]" * 100_000
    text = content[JSON].decode().replace('"attributes": {', f'"attributes": {{"deep": {deep}, ', 1)
    with pytest.raises(ValueError, match="too deeply"):
        QLearning.load(write_zip(tmp_path / "deep.zip", {**content, JSON: text.encode()}))
    with pytest.raises(ValueError, match="non-standard JSON constant NaN"):
        QLearning.load(write_zip(tmp_path / "nan.zip",
                                 {**content, JSON: content[JSON].replace(b'"gamma": 0.99', b'"gamma": NaN')}))
    with pytest.raises(ValueError, match="not UTF-8"):
        QLearning.load(write_zip(tmp_path / "latin.zip", {**content, JSON: b"\xff\xfe" + content[JSON]}))
    with pytest.raises(ValueError, match="not a zip file"):
        QLearning.load(_write(tmp_path / "random.zip", bytes(range(256)) * 10))
    with pytest.raises(FileNotFoundError):
        QLearning.load(tmp_path / "absent.zip")


def test_a_zip_prior_of_another_size_is_refused(zips, tmp_path):
    def eight_by_eight(doc):
        doc["attributes"]["_prior_metadata"]["size"] = 8
        doc["attributes"]["_prior_metadata"]["n_states"] = 64
    with pytest.raises(ValueError, match="prior"):
        GANQLearning.load(edited(zips["gan"], tmp_path / "p.zip", eight_by_eight))


def test_the_stated_caps_admit_large_maps(tmp_path):
    """A 16x16 map's agent (256 states) saves and loads; the caps are far above what the package makes."""
    env = make_env(size=16, map_seed=0)
    model = QLearning(env, seed=0).learn(300)
    model.save(tmp_path / "big.zip")
    assert QLearning.load(tmp_path / "big.zip").q_table.shape == (256, 4)
    assert ser.MAX_N_STATES >= 1000 * 1000 and ser.MAX_TENSOR_BYTES >= 512 * 2**20


def test_load_takes_no_path_from_the_file(tmp_path, monkeypatch):
    """A zip's tensorboard_log (absolute, or climbing out with ../) is ignored: only load's own argument counts."""
    import json as _json
    import zipfile as _zipfile

    import gymnasium as _gym

    from gan_transfer import QLearning as _QLearning

    monkeypatch.chdir(tmp_path)
    env = _gym.make("RandomisedFrozenLake-v0", desc=("SFFF", "FHFH", "FFFH", "HFFG"))
    saved = tmp_path / "agent.zip"
    _QLearning(env, seed=0).learn(100).save(saved)
    with _zipfile.ZipFile(saved) as archive:
        doc, blob = _json.loads(archive.read("agent.json")), archive.read("tensors.safetensors")
    for i, chosen in enumerate([str(tmp_path / "elsewhere" / "abs"), "../../../escaped_tb"]):
        doc["attributes"]["tensorboard_log"] = chosen
        crafted = tmp_path / f"crafted{i}.zip"
        with _zipfile.ZipFile(crafted, "w") as archive:
            archive.writestr("agent.json", _json.dumps(doc))
            archive.writestr("tensors.safetensors", blob)
        model = _QLearning.load(crafted, env=env)
        assert model.tensorboard_log is None
        model.learn(300)
        assert not (tmp_path / "elsewhere").exists() and not (tmp_path / "../../../escaped_tb").resolve().exists()
    mine = tmp_path / "mine"
    model = _QLearning.load(crafted, env=env, tensorboard_log=str(mine))
    assert model.tensorboard_log == str(mine)
