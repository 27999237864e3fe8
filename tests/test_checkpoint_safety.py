"""Prior checkpoints that cannot hijack the loader: crafted files are refused before anything is allocated.

Every crafted file is made here: architecture bombs in the JSON, a safetensors header that declares a
huge tensor in a tiny file, truncated and nested files, NaN, wrong formats, a pickle under the
``.safetensors`` name. A fresh interpreter measures that refusing the bombs leaves its peak memory
(``ru_maxrss``) within 100 MB.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch
from peak_memory import PEAK_KB

from gan_transfer.prior import PolicyGAN, load_prior
from gan_transfer.prior.checkpoint import checkpoint_paths, save_checkpoint, tensor_specs
from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN, load_any_prior, load_conditional_prior
from gan_transfer.prior.limits import MAX_MAP_SIZE, MAX_MIXTURE_PARAMS, MAX_NETWORK_PARAMS
from gan_transfer.prior.mixture import MixturePrior, load_mixture_prior

SMALL_GAN = dict(size=3, generator_hidden=(8, 6), discriminator_hidden=(8,), z_dim=4)
SMALL_COND = dict(size=3, generator_hidden=(8,), discriminator_hidden=(6, 4), z_dim=4)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _save(kind: str, stem: Path) -> Path:
    """A small valid checkpoint of each prior kind; returns its stem."""
    prior = {
        "gan": lambda: PolicyGAN(**SMALL_GAN),
        "conditional": lambda: ConditionalPolicyGAN(**SMALL_COND),
        "mixture": lambda: MixturePrior(size=3, n_components=2),
    }[kind]()
    prior.train_map_ids = ["SFFFHFFFG", "SFFFFFFFG"]
    prior.save(stem)
    return stem


def _edit_meta(stem: Path, edit: Callable[[dict], Any]) -> None:
    meta_path = checkpoint_paths(stem)[1]
    meta = json.loads(meta_path.read_text())
    edit(meta)
    meta_path.write_text(json.dumps(meta))


def _write_tensors(stem: Path, blob: bytes) -> None:
    """Replace the tensor file and record its hash, so only the checks before the hash can refuse it."""
    tensor_path = checkpoint_paths(stem)[0]
    tensor_path.write_bytes(blob)
    _edit_meta(stem, lambda m: m.update(tensors_sha256=hashlib.sha256(blob).hexdigest()))


def _safetensors(header: dict, data: bytes = b"") -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


def _header(stem: Path) -> tuple[dict, bytes]:
    blob = checkpoint_paths(stem)[0].read_bytes()
    (n,) = struct.unpack("<Q", blob[:8])
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def _set(path: str, value: Any) -> Callable[[dict], None]:
    keys = path.split(".")

    def edit(meta: dict) -> None:
        for key in keys[:-1]:
            meta = meta[key]
        meta[keys[-1]] = value

    return edit


# ------------------------------------------------------------------------------------ the bombs
def _bomb_hidden(tmp: Path) -> Path:
    stem = _save("gan", tmp / "hidden")
    _edit_meta(stem, _set("architecture.generator_hidden", [25000, 25000]))
    return stem


def _bomb_under_cap(tmp: Path) -> Path:
    """An architecture under the cap (16 M parameters) beside a tiny tensor file: refused before it is built."""
    stem = _save("gan", tmp / "under_cap")
    _edit_meta(stem, _set("architecture.generator_hidden", [4000, 4000]))
    return stem


def _bomb_size(tmp: Path) -> Path:
    stem = _save("gan", tmp / "size")
    _edit_meta(stem, lambda m: m.update(size=100_000, n_states=10**10))
    return stem


def _bomb_size_float(tmp: Path) -> Path:
    stem = _save("gan", tmp / "size_float")
    _edit_meta(stem, lambda m: m.update(size=1e5))
    return stem


def _bomb_conditional(tmp: Path) -> Path:
    stem = _save("conditional", tmp / "cond_hidden")
    _edit_meta(stem, _set("architecture.discriminator_hidden", [20000, 20000]))
    return stem


def _bomb_components(tmp: Path) -> Path:
    stem = _save("mixture", tmp / "components")
    _edit_meta(stem, _set("architecture.n_components", 100_000))
    return stem


def _bomb_header_tensor(tmp: Path) -> Path:
    """The JSON is honest; the tensor file's header declares a 4 TB tensor and holds a few bytes."""
    stem = _save("gan", tmp / "header_tensor")
    header, data = _header(stem)
    header = {"generator.net.0.weight": {"dtype": "F32", "shape": [10**6, 10**6], "data_offsets": [0, 4 * 10**12]}}
    _write_tensors(stem, _safetensors(header, data[:64]))
    return stem


def _bomb_header_length(tmp: Path) -> Path:
    stem = _save("gan", tmp / "header_length")
    _write_tensors(stem, struct.pack("<Q", 1 << 62) + b"{}")
    return stem


BOMBS = {
    "generator_hidden [25000, 25000]": (_bomb_hidden, "generator_hidden"),
    "generator_hidden [4000, 4000] under the cap, tiny tensors": (_bomb_under_cap, "needs shape"),
    "size 100000": (_bomb_size, "'size'"),
    "size 1e5 (a float)": (_bomb_size_float, "'size'"),
    "conditional discriminator_hidden [20000, 20000]": (_bomb_conditional, "discriminator_hidden"),
    "mixture n_components 100000": (_bomb_components, "n_components"),
    "header declares a 4 TB tensor in a tiny file": (_bomb_header_tensor, "tensor"),
    "header length 2**62": (_bomb_header_length, "header"),
}


@pytest.mark.parametrize("name", list(BOMBS))
def test_bombs_are_refused_naming_the_file_and_the_field(name: str, tmp_path: Path) -> None:
    make, field = BOMBS[name]
    stem = make(tmp_path)
    with pytest.raises(ValueError, match=field) as err:
        load_any_prior(stem)
    assert stem.name in str(err.value)


def test_bombs_are_refused_by_every_loader_and_by_from_tensors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="over the 50,000,000-parameter cap"):
        load_prior(_bomb_hidden(tmp_path))
    with pytest.raises(ValueError, match="over the 50,000,000-parameter cap"):
        load_conditional_prior(_bomb_conditional(tmp_path))
    with pytest.raises(ValueError, match="n_components"):
        load_mixture_prior(_bomb_components(tmp_path))
    # an agent zip hands metadata and tensors straight to from_tensors: the same checks run first
    small = PolicyGAN(**SMALL_GAN)
    meta = small.metadata()
    meta["architecture"]["generator_hidden"] = [25000, 25000]
    with pytest.raises(ValueError, match="generator_hidden"):
        PolicyGAN.from_tensors(small.to_tensors(), meta, source="agent.zip:prior")
    mixture = MixturePrior(size=3, n_components=2)
    meta = mixture.metadata()
    meta["architecture"]["n_components"] = 10**6
    with pytest.raises(ValueError, match="agent.zip:prior.*n_components"):
        MixturePrior.from_tensors(mixture.to_tensors(), meta, source="agent.zip:prior")


_MEASURE = PEAK_KB + r"""
import json, resource, sys
from gan_transfer.prior.conditional_gan import load_any_prior
load_any_prior(sys.argv[1])  # a real checkpoint first: the lazy imports of a load are not counted
start = _peak_kb()
raised = {}
for path in sys.argv[2:]:
    before = _peak_kb()
    try:
        load_any_prior(path)
    except ValueError:
        pass
    else:
        sys.exit(f"{path} was loaded")
    raised[path] = _peak_kb() - before
unit = 1 if sys.platform == "darwin" else 1024  # ru_maxrss is bytes on macOS, kB on Linux
total = _peak_kb() - start
print(json.dumps({"total_mb": total * unit / 2**20, "per_bomb_mb": {k: v * unit / 2**20 for k, v in raised.items()}}))
"""


def test_refusing_the_bombs_keeps_peak_memory_within_100_mb(tmp_path: Path) -> None:
    """Peak RSS of a fresh interpreter before the first bomb and after the last: the raise bounds every bomb's."""
    good = _save("gan", tmp_path / "good")
    bombs = [str(make(tmp_path)) for make, _ in BOMBS.values()]
    pickled = tmp_path / "pickled"
    _save("gan", pickled)
    _write_tensors(pickled, pickle.dumps({"w": list(range(1000))}))
    cmd = [sys.executable, "-c", _MEASURE, str(good), *bombs, str(pickled)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["total_mb"] < 100, result


# ------------------------------------------------------------------------------- damaged files
def test_truncated_files_are_refused(tmp_path: Path) -> None:
    stem = _save("gan", tmp_path / "p")
    tensor_path, meta_path = checkpoint_paths(stem)
    blob, meta_text = tensor_path.read_bytes(), meta_path.read_text()
    (n_header,) = struct.unpack("<Q", blob[:8])
    for cut, message in ((4, "shorter than its 8-byte"), (8 + n_header // 2, "header"), (len(blob) - 10, "truncated")):
        _write_tensors(stem, blob[:cut])
        with pytest.raises(ValueError, match=message):
            load_prior(stem)
    tensor_path.write_bytes(blob)
    meta_path.write_text(meta_text[: len(meta_text) // 2])
    with pytest.raises(ValueError, match="not valid JSON"):
        load_prior(stem)
    meta_path.write_text("")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_prior(stem)


@pytest.mark.parametrize("kind", ["gan", "conditional", "mixture"])
def test_mismatched_extra_and_missing_tensors_are_refused(kind: str, tmp_path: Path) -> None:
    stem = _save(kind, tmp_path / "p")
    loader = {"gan": load_prior, "conditional": load_conditional_prior, "mixture": load_mixture_prior}[kind]
    prior = loader(stem)
    tensors, meta = prior.to_tensors(), prior.metadata()
    name = next(k for k in tensors if k.endswith("weight") or k == "means")
    other_dtype = tensors[name].float() if tensors[name].dtype == torch.float64 else tensors[name].double()
    for bad, message in (
        (dict(tensors, **{name: torch.zeros(2, 2, dtype=tensors[name].dtype)}), "has shape"),
        (dict(tensors, **{name: other_dtype}), "needs shape"),
        (dict(tensors, extra=torch.zeros(1)), "unexpected"),
        ({k: v for k, v in tensors.items() if k != name}, "lacks tensor"),
        (dict(tensors, train_map_ids=torch.zeros(2, 5, dtype=torch.uint8)), "map ids"),
    ):
        save_checkpoint(bad, meta, stem)
        with pytest.raises(ValueError, match=message) as err:
            loader(stem)
        assert "p.safetensors" in str(err.value)
    # a file's header names the tensors: they are compared before the file is read
    save_checkpoint(tensors, meta, stem)
    header, _ = _header(stem)
    assert {k for k in header if k != "__metadata__"} == set(tensor_specs(tensors))


def test_layout_is_exactly_what_each_prior_saves() -> None:
    """The names and shapes computed from the metadata alone equal the modules' own (so neither can drift)."""
    priors = [
        PolicyGAN(**SMALL_GAN),
        PolicyGAN(size=5, generator_hidden=(7,), discriminator_hidden=(5, 3, 2), z_dim=3, bn_momentum=0.5),
        ConditionalPolicyGAN(**SMALL_COND),
        ConditionalPolicyGAN(size=4, generator_hidden=(5, 4, 3), discriminator_hidden=(2,), z_dim=1),
        MixturePrior(size=3, n_components=4),
    ]
    for prior in priors:
        specs = tensor_specs(prior.to_tensors())
        layout = type(prior).tensor_layout(prior.metadata())
        assert {k: v for k, v in specs.items() if k not in layout.id_tensors} == layout.tensors, prior


def test_caps_admit_every_prior_the_package_makes_up_to_64x64() -> None:
    assert MAX_MAP_SIZE == 64
    metas = [
        PolicyGAN(size=2).metadata(),
        ConditionalPolicyGAN(size=2).metadata(),
        MixturePrior(size=2, n_components=8).metadata(),
    ]
    for meta in metas:
        for size in (2, 4, 8, 16, 64):
            meta = dict(meta, size=size, n_states=size * size)
            if meta["format"].endswith("mixture_prior"):
                if 8 * (1 + 64 * size**2 + (4 * size**2) ** 2) > MAX_MIXTURE_PARAMS:
                    continue  # a full-covariance mixture over 16 x 16 tables and beyond is over its own cap
            layout = (MixturePrior if "mixture" in meta["format"] else
                      ConditionalPolicyGAN if "conditional" in meta["format"] else PolicyGAN).tensor_layout(meta)
            gen = sum(torch.Size(s).numel() for k, (_, s) in layout.tensors.items() if k.startswith("generator"))
            assert gen <= MAX_NETWORK_PARAMS
    with pytest.raises(ValueError, match="'size' is 65"):
        PolicyGAN.tensor_layout(dict(PolicyGAN(size=2).metadata(), size=65, n_states=65 * 65))


# ----------------------------------------------------------------------------------- bad JSON
@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (_set("size", "4"), "'size'"),
        (_set("size", True), "'size'"),
        (_set("size", 1), "'size'"),
        (_set("n_states", 10), "'n_states'"),
        (_set("architecture.generator_hidden", []), "generator_hidden"),
        (_set("architecture.generator_hidden", [8, -6]), "generator_hidden"),
        (_set("architecture.generator_hidden", [8.0, 6]), "generator_hidden"),
        (_set("architecture.generator_hidden", "8,6"), "generator_hidden"),
        (_set("architecture.generator_hidden", [1] * 100), "generator_hidden"),
        (_set("architecture.z_dim", 0), "z_dim"),
        (_set("architecture.z_dim", 10**12), "z_dim"),
        (_set("architecture.bn_momentum", 0), "bn_momentum"),
        (_set("architecture.leaky_slope", "0.2"), "leaky_slope"),
        (lambda m: m["architecture"].pop("discriminator_hidden"), "discriminator_hidden' is missing"),
        (_set("architecture", [1, 2]), "architecture"),
        (_set("q_scale.low", 2.0), "q_scale"),
        (_set("untrained", "no"), "untrained"),
        (_set("dataset", [1]), "dataset"),
        (_set("format", "gan_transfer.mixture_prior"), "format"),
        (_set("format_version", 2), "format version"),
    ],
)
def test_every_metadata_field_is_checked(edit: Callable[[dict], None], field: str, tmp_path: Path) -> None:
    stem = _save("gan", tmp_path / "p")
    _edit_meta(stem, edit)
    with pytest.raises(ValueError, match=field) as err:
        load_prior(stem)
    assert "p.json" in str(err.value)


def test_nested_json_and_nan_are_refused(tmp_path: Path) -> None:
    stem = _save("gan", tmp_path / "p")
    meta_path = checkpoint_paths(stem)[1]
    good = json.loads(meta_path.read_text())
    text = json.dumps(dict(good, training="HOLE")).replace('"HOLE"', "[" * 100_000 + "]" * 100_000)
    meta_path.write_text(text)
    with pytest.raises(ValueError, match="nests JSON"):
        load_any_prior(stem)
    for constant in ("NaN", "Infinity", "-Infinity"):
        meta_path.write_text(json.dumps(good).replace('"low": -1.0', f'"low": {constant}'))
        with pytest.raises(ValueError, match="non-standard JSON constant"):
            load_prior(stem)
    meta_path.write_text(json.dumps(good))
    header, data = _header(stem)
    header["__metadata__"] = {"x": [[[[[["deep"]]]]]]}
    _write_tensors(stem, _safetensors(header, data))
    with pytest.raises(ValueError, match="nests JSON"):
        load_prior(stem)


def test_wrong_format_names_are_refused(tmp_path: Path) -> None:
    stem = _save("gan", tmp_path / "p")
    _edit_meta(stem, _set("format", "gan_transfer.something_else"))
    with pytest.raises(ValueError, match="known prior formats"):
        load_any_prior(stem)
    _edit_meta(stem, _set("format", 7))
    with pytest.raises(ValueError, match="'format' is 7"):
        load_any_prior(stem)
    mixture = _save("mixture", tmp_path / "m")
    with pytest.raises(ValueError, match="not a Policy GAN checkpoint"):
        load_prior(mixture)
    with pytest.raises(ValueError, match="not a conditional Policy GAN checkpoint"):
        load_conditional_prior(mixture)
    assert isinstance(load_any_prior(mixture), MixturePrior)


class _CreatesFile:
    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple:
        return (Path.touch, (self.path,))


def test_a_pickle_named_safetensors_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_CreatesFile(marker))
    for kind, loader in (("gan", load_prior), ("conditional", load_conditional_prior), ("mixture", load_mixture_prior)):
        stem = _save(kind, tmp_path / kind)
        _write_tensors(stem, payload)
        for load in (loader, load_any_prior):
            with pytest.raises(ValueError, match="not a valid safetensors file"):
                load(checkpoint_paths(stem)[0])
    torch.save({"x": _CreatesFile(marker)}, tmp_path / "torch.safetensors")
    (tmp_path / "torch.json").write_text((tmp_path / "gan.json").read_text())
    with pytest.raises(ValueError):
        load_any_prior(tmp_path / "torch.safetensors")
    assert not marker.exists()


# -------------------------------------------------------------------------- real priors still load
def test_the_shipped_priors_still_load(tmp_path: Path) -> None:
    default = load_prior("default", expected_n_states=16)
    assert isinstance(default, PolicyGAN) and default.train_map_ids
    conditional = load_any_prior("conditional_4x4", expected_n_states=16)
    assert isinstance(conditional, ConditionalPolicyGAN) and conditional.train_map_ids
    from gan_transfer.prior.grid_conditional import GridConditionalGAN

    any_size = load_any_prior("conditional", expected_n_states=144)
    assert isinstance(any_size, GridConditionalGAN) and any_size.size == 12 and any_size.train_map_ids
    assert isinstance(load_any_prior("default"), PolicyGAN)
    from gan_transfer.prior.policy_gan import default_prior_path

    assert isinstance(load_any_prior(checkpoint_paths(default_prior_path())[1]), PolicyGAN)
    # a folder holding one checkpoint of any kind: its JSON picks the loader
    _save("conditional", tmp_path / "only")
    assert isinstance(load_any_prior(tmp_path), ConditionalPolicyGAN)
