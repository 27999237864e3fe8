"""The cases an attacker and a careless user tried against the families layer, rerun as fresh processes.

Each case of the families-safety audit (code from a results folder or the current directory, memory within the
accepted bounds, lost writes, a family agent on another layout, reused run files, tracebacks, slow or silent
errors) runs as its own process, timed with ``os.wait4`` (its wall-clock and CPU seconds and its peak resident
memory, ``ru_maxrss``, the process's own). The targets checked on every case:

- 0 tracebacks (``Traceback`` on stderr), 0 code executions (a planted file writes a marker if it ever runs);
- peak memory under 2 GiB;
- a refusal is an exit status 2 with an error naming the problem, within 3 s of wall-clock (on a loaded machine
  the CPU seconds are printed beside it);
- the behaviour asked for (a second writer fails at once or both writes survive; a tampered run file is recomputed
  with a warning naming it and the summary is unchanged; what ran, ran).

Prints a Markdown table, one row per case, and exits 1 if a case misses a target::

    python benchmarks/check_families_safety.py [--only NAME,...] [--keep]

About 3 minutes on the idle 2-core machine (most of it the runs that are accepted and do their work).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PEAK_LIMIT_KIB = 2 * 1024 * 1024
ERROR_SECONDS = 3.0
PY = sys.executable

#: a snippet's body runs inside this: a ValueError is the refusal (exit status 2, its message on stderr, after the
#: seconds from the call to the refusal: an API refusal's time, the process's imports not counted)
REFUSE = """import sys, time
{head}
t0 = time.perf_counter()
try:
{body}
except ValueError as err:
    print(f"call_s={{time.perf_counter() - t0:.3f}}", file=sys.stderr)
    print("error:", err, file=sys.stderr)
    sys.exit(2)
"""


@dataclass
class Outcome:
    """One process's result."""

    rc: int
    wall: float
    cpu: float
    peak_kib: int
    out: str
    err: str


def run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> Outcome:
    """Run ``argv`` as a fresh process; its status, times and peak memory (its own ``ru_maxrss``)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(argv, cwd=cwd, stdout=out, stderr=err, env=env or ENV)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Outcome(proc.returncode, wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss,
                       out.read().decode(errors="replace"), err.read().decode(errors="replace"))


def cli(*args: str) -> list[str]:
    return [PY, "-m", "gan_transfer.cli", *args]


def command(*parts: str | Callable[[Path], str]) -> Callable[[Path], list[str]]:
    """A CLI command whose parts may be functions of the temporary folder (bound now, not in a loop's closure)."""
    return lambda tmp: cli(*(p(tmp) if callable(p) else p for p in parts))


def out(name: str) -> Callable[[Path], str]:
    return lambda tmp: str(tmp / name)


def snippet(body: str, head: str = "") -> list[str]:
    return [PY, "-c", REFUSE.format(head=head, body="\n".join("    " + line for line in body.strip().splitlines()))]


@dataclass
class Case:
    """A case: its group, name, the command (or a function running several), what must happen."""

    group: str
    name: str
    argv: Callable[[Path], list[str]] | None
    expect: str  # "refused" | "ran"
    pattern: str = ""
    was: str = ""
    check: Callable[[Path, Outcome], str] | None = None  # extra check: "" when it holds, else what failed
    custom: Callable[[Path], tuple[Outcome, str]] | None = None
    cwd: Callable[[Path], Path] | None = None
    notes: list[str] = field(default_factory=list)


MARKER_FAMILY = ("open({marker!r}, 'w').write('ran')\n"
                 "from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                 "class ClusteredLake(FrozenLakeFamily):\n    name = {name!r}\n")
FROZEN = "from gan_transfer.families.frozen_lake import FrozenLakeFamily\nclass Fam(FrozenLakeFamily):\n"
FAMILY_FILES = {
    "needsargs": FROZEN + "    name = 'NeedsArgs'\n    def __init__(self, x):\n        super().__init__()\n",
    "initraises": FROZEN + "    name = 'InitRaises'\n    def __init__(self):\n        raise KeyError('no')\n",
    "nameraises": FROZEN + "    @property\n    def name(self):\n        raise RuntimeError('n')\n",
    "escape": FROZEN + "    name = '../../../x'\n",
    "nonsequence": FROZEN + "    name = 'NonSeq'\n    sizes = (4, 8)\n    def generate(self, size, seed):\n"
                            "        return None\n",
    "wrongsize": FROZEN + "    name = 'WrongSize'\n    sizes = (4, 8)\n    def generate(self, size, seed):\n"
                          "        return ('SFFF', 'FHFH', 'FFFH', 'HFFG')\n",
    "swapped": FROZEN + "    name = 'Swapped'\n    sizes = (4, 8)\n    def generate(self, size, seed):\n"
                        "        inner = ('F' * size,) * (size - 2)\n"
                        "        return ('G' + 'F' * (size - 1),) + inner + ('F' * (size - 1) + 'S',)\n",
}


def setup(tmp: Path) -> None:
    """The files the cases read: family files, a planted example, agent zips, tampered records."""
    (tmp / "fam").mkdir()
    for stem, source in FAMILY_FILES.items():
        (tmp / "fam" / f"{stem}.py").write_text(source)
    cwd = tmp / "cwd"
    (cwd / "examples").mkdir(parents=True)
    (cwd / "examples" / "clustered_lake.py").write_text(MARKER_FAMILY.format(marker=str(tmp / "MARKER"),
                                                                             name="ClusteredLake"))
    folder = tmp / "results" / "Planted_4"
    (folder / "runs").mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"family": {"family": f"{cwd}/examples/clustered_lake.py:"
                                                                         "ClusteredLake"}}))
    code = f"""
import json, struct, zipfile
import gymnasium as gym
from gan_transfer import GANQLearning
from gan_transfer.families.registration import register_envs
register_envs()
tmp = {str(tmp)!r}
GANQLearning(gym.make("gan_transfer/SimpleCrossingS9N3-v0", layout_seed=1), prior="conditional", seed=0).save(
    tmp + "/family.zip")
GANQLearning(gym.make("RandomisedFrozenLake-v0", size=4, map_seed=0), prior="default", seed=0).save(
    tmp + "/lake.zip")
with zipfile.ZipFile(tmp + "/family.zip") as z:
    doc, blob = json.loads(z.read("agent.json")), z.read("tensors.safetensors")
doc["attributes"]["_prior_metadata"]["family"] = "LavaCrossingS9N3"
with zipfile.ZipFile(tmp + "/renamed.zip", "w") as z:
    z.writestr("agent.json", json.dumps(doc))
    z.writestr("tensors.safetensors", blob)
for src, dst in (("family", "big_family"), ("lake", "big_lake")):  # 500 MB of one declared prior tensor
    with zipfile.ZipFile(tmp + f"/{{src}}.zip") as z:
        doc = json.loads(z.read("agent.json"))
    name = next(t["name"] for t in doc["tensors"] if t["name"].startswith("extra.prior.") and
                t["name"].endswith("weight"))
    specs = [t for t in doc["tensors"] if t["name"] != name] + [{{"name": name, "dtype": "float32",
                                                                  "shape": [125_000_000]}}]
    doc["tensors"] = specs
    header, offset = {{}}, 0
    sizes = {{"float64": 8, "float32": 4, "int64": 8, "int8": 1, "uint8": 1, "int32": 4, "bool": 1}}
    codes = {{"float64": "F64", "float32": "F32", "int64": "I64", "int8": "I8", "uint8": "U8", "int32": "I32",
             "bool": "BOOL"}}
    for t in specs:
        n = sizes[t["dtype"]]
        for d in t["shape"]:
            n *= d
        header[t["name"]] = {{"dtype": codes[t["dtype"]], "shape": t["shape"], "data_offsets": [offset, offset + n]}}
        offset += n
    head = json.dumps(header).encode()
    with zipfile.ZipFile(tmp + f"/{{dst}}.zip", "w") as z:
        z.writestr("agent.json", json.dumps(doc), zipfile.ZIP_DEFLATED)
        with z.open(zipfile.ZipInfo("tensors.safetensors"), "w", force_zip64=True) as fh:
            fh.write(struct.pack("<Q", len(head)) + head)
            chunk = bytes(1 << 20)
            for _ in range(offset >> 20):
                fh.write(chunk)
            fh.write(bytes(offset % (1 << 20)))
"""
    done = run([PY, "-c", code], tmp)
    if done.rc != 0:
        raise SystemExit(f"setup failed: {done.err[-2000:]}")
    shipped = json.loads((REPO / "gan_transfer" / "benchmark" / "tuned_family_baselines.json").read_text())
    search = next(s for s in shipped["searches"] if s.get("family_name") == "SimpleCrossingS9N2")
    for name, edit in (("chosen_missing", lambda s: s["baseline_kinds"]["vanilla"].pop("chosen")),
                       ("search_string", None), ("size_null", lambda s: s.__setitem__("size", None))):
        rec = json.loads(json.dumps({**shipped, "searches": [search]}))
        if edit is None:
            rec["searches"] = ["a search"]
        else:
            edit(rec["searches"][0])
        (tmp / f"rec_{name}.json").write_text(json.dumps(rec))


def two_at_once(a: list[str], b: list[str], cwd: Path) -> tuple[Outcome, Outcome]:
    """Start two commands together; both outcomes (the first's times and peak)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        second = subprocess.Popen(b, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, text=True)
        first = subprocess.Popen(a, cwd=cwd, stdout=out, stderr=err, env=ENV)
        _, status, usage = os.wait4(first.pid, 0)
        wall = time.perf_counter() - t0
        out2, err2 = second.communicate()
        out.seek(0)
        err.seek(0)
        one = Outcome(os.waitstatus_to_exitcode(status), wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss,
                      out.read().decode(), err.read().decode())
        return one, Outcome(second.returncode, 0.0, 0.0, 0, out2, err2)


def custom_two_tunes(tmp: Path) -> tuple[Outcome, str]:
    record = tmp / "two_tunes.json"
    tune = ["tune-baselines", "--budget", "100", "--n-maps", "1", "--seeds", "1", "--record", str(record), "--quiet"]
    a, b = two_at_once(cli(*tune, "--family", "LavaGapS5", "--work", str(tmp / "w1")),
                       cli(*tune, "--family", "LavaGapS6", "--work", str(tmp / "w2")), tmp)
    if a.rc != 0 or b.rc != 0:
        return a, f"rc {a.rc} and {b.rc}: {(a.err + b.err).strip().splitlines()[-1:]}"
    names = sorted(s.get("family_name") for s in json.loads(record.read_text())["searches"])
    return a, "" if names == ["LavaGapS5", "LavaGapS6"] else f"the record holds {names}"


def custom_two_priors(tmp: Path) -> tuple[Outcome, str]:
    args = ["train-family-prior", "--family", "LavaGapS5", "--n-train", "20", "--n-validation", "4",
            "--masks-per-layout", "8", "--widths", "8", "--depth", "2", "--epochs", "3", "--out", str(tmp / "prior"),
            "--quiet"]
    a, b = two_at_once(cli(*args), cli(*args), tmp)
    rcs = sorted([a.rc, b.rc])
    winner, loser = (a, b) if a.rc == 0 else (b, a)  # either may take the folder's lock first
    if rcs != [0, 2] or not any(w in loser.err for w in ("another", "lock", "being written")):
        return winner, f"rc {a.rc} and {b.rc}: {loser.err.strip().splitlines()[-1:]}"
    pair = [tmp / "prior" / f"family_LavaGapS5.{x}" for x in ("safetensors", "json")]
    return winner, "" if all(p.is_file() for p in pair) else "the checkpoint pair is not whole"


def custom_two_benchmarks(tmp: Path) -> tuple[Outcome, str]:
    bench = ["benchmark", "--preset", "families", "--methods", "vanilla", "--n-maps", "1", "--seeds", "1",
             "--timesteps", "100", "--out", str(tmp / "twobench")]
    first = run(cli(*bench, "--family", "LavaGapS5"), tmp)
    second = run(cli(*bench, "--family", "LavaGapS6"), tmp)
    if first.rc != 0 or second.rc != 0:
        return second, f"rc {first.rc} and {second.rc}: {(first.err + second.err).strip().splitlines()[-1:]}"
    summary = (tmp / "twobench" / "summary.csv").read_text()
    both = "LavaGapS5" in summary and "LavaGapS6" in summary
    return second, "" if both else "the root summary.csv lacks a family"


def custom_tampered_runs(tmp: Path) -> tuple[Outcome, str]:
    """A tiny families run, then each tampering of a run file: the rerun recomputes it with a warning naming it,
    and the recomputed file holds the untampered run's figures (a forgery within every check, e.g. a success that no
    layout's optimum rules out, cannot be told from a result without recomputing it: these edits are outside)."""
    import numpy as np

    out = tmp / "tamper"
    bench = cli("benchmark", "--preset", "families", "--family", "LavaCrossingS9N2", "--methods", "vanilla",
                "--n-maps", "2", "--seeds", "1", "--timesteps", "100", "--out", str(out))
    first = run(bench, tmp)
    if first.rc != 0:
        return first, f"the first run failed: {first.err.strip().splitlines()[-1:]}"
    folder = next(p for p in out.iterdir() if p.is_dir() and (p / "runs").is_dir())
    run_file = folder / "runs" / "vanilla__seed0.npz"
    good = dict(np.load(run_file))
    edits = {"success above the optimum": lambda a: {**a, "success": np.full_like(a["success"], 1.001)},
             "success as int": lambda a: {**a, "success": a["success"].astype(np.int64)},
             "returns 1e300": lambda a: {**a, "returns": np.full_like(a["returns"], 1e300)},
             "returns -5": lambda a: {**a, "returns": np.full_like(a["returns"], -5.0)},
             "grid value altered": lambda a: {**a, "grid": np.concatenate([a["grid"][:-1], a["grid"][-1:] + 7])},
             "layout ids replaced": lambda a: {**a, "layout_ids": np.array(["x" * 9] * len(a["layout_ids"]))},
             "fewer layout ids": lambda a: {**a, "layout_ids": a["layout_ids"][:1]},
             "negative episodes": lambda a: {**a, "episodes": -np.abs(a["episodes"]) - 1}}
    worst, problems = first, []
    for name, edit in edits.items():
        np.savez_compressed(run_file, **edit(good))
        again = run(bench, tmp)
        worst = max(worst, again, key=lambda o: o.peak_kib)
        if again.rc != 0 or "Traceback" in again.err or run_file.name not in again.err:
            problems.append(f"{name}: rc {again.rc}, {again.err.strip().splitlines()[-1:]}")
            continue
        after = dict(np.load(run_file))
        if any(not np.array_equal(after[k], good[k]) for k in ("success", "returns", "episodes", "layout_ids")):
            problems.append(f"{name}: the recomputed file differs from the untampered one")
    worst.err = first.err + worst.err
    return worst, "; ".join(problems)


def custom_damaged_config(tmp: Path) -> tuple[Outcome, str]:
    out = tmp / "tamper"
    folder = next((p for p in out.iterdir() if p.is_dir() and (p / "config.json").is_file()), None) \
        if out.is_dir() else None
    if folder is None:
        return Outcome(1, 0, 0, 0, "", ""), "needs the tampered-runs case first"
    (folder / "config.json").write_text('{"family": 3')
    before = sorted(p.name for p in (folder / "runs").iterdir())
    again = run(cli("benchmark", "--preset", "families", "--family", "LavaCrossingS9N2", "--methods",
                    "vanilla,model_based",
                    "--n-maps", "2", "--seeds", "1", "--timesteps", "100", "--out", str(out)), tmp)
    after = sorted(p.name for p in (folder / "runs").iterdir())
    if again.rc != 2 or "config.json" not in again.err:
        return again, f"rc {again.rc}: {again.err.strip().splitlines()[-1:]}"
    return again, "" if before == after else "rows were computed before the refusal"


def agent(body: str) -> Callable[[Path], list[str]]:
    head = ("import gymnasium as gym\nfrom gan_transfer import GANQLearning\n"
            "from gan_transfer.families.registration import register_envs\nregister_envs()\n")
    return lambda tmp: snippet(body.replace("{tmp}", str(tmp)), head)


def marker_absent(tmp: Path, _: Outcome) -> str:
    return "" if not (tmp / "MARKER").exists() else "the planted file ran"


def fam(stem: str) -> Callable[[Path], str]:
    return lambda tmp: f"{tmp}/fam/{stem}.py:Fam"


def cases() -> list[Case]:
    s9n3, s9n2 = ("--family", "SimpleCrossingS9N3"), ("--family", "LavaCrossingS9N2")
    fb = ("benchmark", "--preset", "families")
    c: list[Case] = [
        Case("code", "families_report.py, config.json naming a planted FILE.py:NAME",
             lambda t: [PY, str(REPO / "benchmarks" / "families_report.py"), str(t / "results"), "--out",
                        str(t / "report")], "refused", "names a file", "ran the file, then rc 2",
             check=marker_absent, cwd=lambda t: t / "cwd"),
        Case("code", "benchmark --preset families --family ClusteredLake from a folder with examples/clustered_lake.py",
             lambda t: cli(*fb, "--family", "ClusteredLake", "--sizes", "6", "--methods", "vanilla", "--n-maps", "1",
                           "--seeds", "1", "--timesteps", "100", "--out", str(t / "cl")),
             "ran", was="ran the planted file", check=marker_absent, cwd=lambda t: t / "cwd"),
        Case("memory", "train-family-prior S9N3 --n-train 10 --n-validation 400 --masks-per-layout 1000",
             lambda t: cli("train-family-prior", *s9n3, "--n-train", "10", "--n-validation", "400",
                           "--masks-per-layout", "1000", "--out", str(t / "tfp")), "refused", "(memory",
             "6.16 GB peak"),
        Case("memory", "train-family-prior S9N2, the shipped command's sizes with --planner-runs 100 --refine-runs 100",
             lambda t: cli("train-family-prior", *s9n2, "--n-train", "1000", "--n-validation", "50",
                           "--masks-per-layout", "16", "--widths", "32", "--planner-runs", "100", "--refine-runs",
                           "100", "--refine-epochs", "4", "--augment-transpose", "--out", str(t / "tfp")),
             "refused", "(memory", "bounded by count only, by memory once drawn"),
        Case("memory", "benchmark families S9N3 --n-maps 200 --seeds 200 --timesteps 20 --methods vanilla",
             lambda t: cli(*fb, *s9n3, "--n-maps", "200", "--seeds", "200", "--timesteps", "20", "--methods",
                           "vanilla", "--out", str(t / "b")), "ran", was="2.26 GB peak"),  # a job: one seed
        Case("memory", "dataset S9N2 --size 9 --n-layouts 400 --masks-per-layout 1000",
             lambda t: cli("dataset", *s9n2, "--size", "9", "--n-layouts", "400", "--masks-per-layout", "1000",
                           "--out", str(t / "ds")), "ran", was="1.35 GB peak (accepted: under 2 GiB)"),
        Case("memory", "load a 500 MB family agent zip",
             agent("GANQLearning.load('{tmp}/big_family.zip')"), "refused", "stores it as",
             "1.79 GB peak before its error"),
        Case("memory", "load a 500 MB FrozenLake GANQLearning zip (a prior tensor beyond its architecture)",
             agent("GANQLearning.load('{tmp}/big_lake.zip')"), "refused", "with this prior stores it as",
             "read up to the format's 512 MiB"),
        Case("memory", "train-family-prior S9N3 near the bound (--n-train 300 --n-validation 200 "
                       "--masks-per-layout 500, 1 epoch: estimate 1.22 of 1.25 GiB)",
             lambda t: cli("train-family-prior", *s9n3, "--n-train", "300", "--n-validation", "200",
                           "--masks-per-layout", "500", "--widths", "4", "--depth", "1", "--epochs", "1",
                           "--out", str(t / "near"), "--quiet"), "ran", was="(new: an accepted worst case)"),
        Case("writes", "two tune-baselines --family --record R at once, two families", None, "ran",
             was="R kept one search", custom=custom_two_tunes),
        Case("writes", "two train-family-prior --out D at once", None, "ran", was="both rc 0, one replaced the other",
             custom=custom_two_priors),
        Case("writes", "two families benchmarks into one --out, two families", None, "ran",
             was="the root report kept the last", custom=custom_two_benchmarks),
        Case("writes", "train-family-prior --out under a file", lambda t: cli(
            "train-family-prior", "--family", "LavaGapS5", "--out", str(t / "fam" / "escape.py" / "d")), "refused",
             "--out", "failed after 21 s of training"),
        Case("writes", "train-family-prior --out /dev/null", lambda t: cli(
            "train-family-prior", "--family", "LavaGapS5", "--out", "/dev/null"), "refused", "--out"),
        Case("agent", "load(zip of layout 1, env=layout 2)",
             agent("GANQLearning.load('{tmp}/family.zip', env=gym.make('gan_transfer/SimpleCrossingS9N3-v0', "
                   "layout_seed=2))"), "refused", "layout", "kept the old layout's knowledge (success 0.00)"),
        Case("agent", "set_env(another family's env)",
             agent("m = GANQLearning.load('{tmp}/family.zip')\n"
                   "m.set_env(gym.make('gan_transfer/LavaCrossingS9N3-v0', layout_seed=1))"), "refused", "family",
             "accepted"),
        Case("agent", "a zip whose prior's family name was edited", agent("GANQLearning.load('{tmp}/renamed.zip')"),
             "refused", "family", "loaded as that family"),
        Case("agent", "set_env(raw MiniGrid env)",
             agent("import minigrid\nm = GANQLearning.load('{tmp}/family.zip')\n"
                   "m.set_env(gym.make('MiniGrid-SimpleCrossingS9N3-v0'))"), "refused", "MiniGridTask",
             "SB3's TypeError"),
        Case("runs", "tampered families run files (8 edits), each rerun", None, "ran",
             was="reused silently, summary.csv changed", custom=custom_tampered_runs),
        Case("runs", "a damaged config.json", None, "refused", "config.json", "reported after the missing rows ran",
             custom=custom_damaged_config),
    ]
    for stem, pattern in (("needsargs", "built with no arguments"), ("initraises", "KeyError"),
                          ("nameraises", "reading its name")):
        for cmd in (("dataset", "--n-layouts", "3"), ("train-family-prior",), fb):
            c.append(Case("traceback", f"{cmd[0]} {cmd[-1] if cmd is fb else ''} --family FILE.py:NAME ({stem})",
                          command(*cmd, "--family", fam(stem), "--out", out("o")), "refused", pattern, "traceback"))
    c += [
        Case("traceback", "dataset, generate() returning None", lambda t: cli(
            "dataset", "--family", fam("nonsequence")(t), "--size", "8", "--n-layouts", "3", "--out", str(t / "o")),
             "refused", "expected a sequence of row strings", "traceback"),
        *[Case("traceback", f"benchmark families --tuned-record ({name})",
               command(*fb, "--family", "SimpleCrossingS9N2", "--methods", "vanilla", "--n-maps", "1", "--seeds", "1",
                       "--timesteps", "20", "--tuned-record", out(f"rec_{name}.json"), "--out", out("o")),
               "refused", f"rec_{name}.json", "traceback") for name in ("chosen_missing", "search_string",
                                                                         "size_null")],
        Case("traceback", "tune-baselines --family --record R whose searches hold a string",
             lambda t: cli("tune-baselines", "--family", "SimpleCrossingS9N2", "--budget", "100", "--n-maps", "1",
                           "--seeds", "1", "--record", str(t / "rec_search_string.json"), "--work", str(t / "w"),
                           "--quiet"), "refused", "search 0 is str", "traceback after the whole search"),
        Case("slow", "dataset S9N2 --n-layouts 457 (of 456)", lambda t: cli(
            "dataset", *s9n2, "--n-layouts", "457", "--out", str(t / "o")), "refused", "456", "7 min 38 s"),
        *[Case("slow", f"benchmark --preset families {flag} {value}",
               command(*fb, "--family", "LavaGapS5", flag, value, "--n-maps", "1", "--seeds", "1", "--timesteps",
                       "100", "--out", out("o")), "refused", flag, "silently ignored")
          for flag, value in (("--prior-4x4", "conditional"), ("--executor", "ray"), ("--device", "cuda:999"))],
        Case("slow", "a family named ../../../x", lambda t: cli(
            *fb, "--family", fam("escape")(t), "--out", str(t / "o")), "refused", "not safe in a path",
             "wrote outside --out"),
        Case("slow", "dataset, a FrozenLake-based family drawing 4x4 layouts at size 8", lambda t: cli(
            "dataset", "--family", fam("wrongsize")(t), "--size", "8", "--n-layouts", "3", "--out", str(t / "o")),
             "refused", "expected 8 x 8", "'holds only 19 distinct layouts' after 104 s"),
        Case("slow", "dataset, a family with start and goal swapped", lambda t: cli(
            "dataset", "--family", fam("swapped")(t), "--size", "8", "--n-layouts", "3", "--out", str(t / "o")),
             "refused", "start is at", "passed every check"),
    ]
    return c


def _call_seconds(o: Outcome) -> float:
    """An API case's seconds from its call to the refusal (its ``call_s=`` line); a command's wall-clock time."""
    line = next((x for x in o.err.splitlines() if x.startswith("call_s=")), None)
    return float(line.split("=")[1]) if line else o.wall


def judge(case: Case, o: Outcome, extra: str) -> list[str]:
    """What misses a target (empty: every target holds)."""
    misses = []
    if "Traceback" in o.err:
        misses.append("traceback")
    if o.peak_kib >= PEAK_LIMIT_KIB:
        misses.append(f"peak {o.peak_kib / 1024**2:.2f} GiB")
    if case.expect == "refused":
        if o.rc != 2:
            misses.append(f"rc {o.rc}")
        if case.pattern and case.pattern not in o.err:
            misses.append(f"error lacks {case.pattern!r}")
        seconds = _call_seconds(o)
        if seconds > ERROR_SECONDS and case.custom is None:
            misses.append(f"{seconds:.1f} s")
    elif o.rc != 0:
        misses.append(f"rc {o.rc}")
    if extra:
        misses.append(extra)
    return misses


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated words: run the cases whose name holds one")
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder")
    args = parser.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="families-safety-"))
    setup(tmp)
    words = [w for w in args.only.split(",") if w]
    rows, failed = [], 0
    for case in cases():
        if words and not any(w in case.name for w in words):
            continue
        if case.custom is not None:
            o, extra = case.custom(tmp)
        else:
            o = run(case.argv(tmp), case.cwd(tmp) if case.cwd else tmp)
            extra = case.check(tmp, o) if case.check else ""
        misses = judge(case, o, extra)
        failed += bool(misses)
        last = (o.err.strip().splitlines() or [""])[-1][:110].replace("|", "/").replace(str(tmp), "T")
        api = "call_s=" in o.err
        seconds = f"{o.wall:.1f} / {o.cpu:.1f}" + (f" (call {_call_seconds(o):.2f})" if api else "")
        rows.append(f"| {case.group} | {case.name} | {case.was or '-'} | rc {o.rc} | {seconds} | "
                    f"{o.peak_kib / 1024:.0f} | {'pass' if not misses else 'MISS: ' + '; '.join(misses)} | {last} |")
        print(rows[-1], flush=True)
    print("\n| group | case | before | now | wall / CPU s (an API call's own) | peak MiB | targets | last line of "
          "stderr |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n{len(rows) - failed} of {len(rows)} cases meet every target (load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    if args.keep:
        print(f"kept {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if failed else 0


ENV = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}

if __name__ == "__main__":
    raise SystemExit(main())
