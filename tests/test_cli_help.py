"""The command line explains itself: help with no arguments, ``--version``, every option's help with its default,
a parser that imports no torch, ``info`` listing the shipped priors, ``verify-prior``'s progress and notes."""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from pathlib import Path

import pytest

from gan_transfer import argtypes
from gan_transfer.cli import build_parser, main
from gan_transfer.version import __version__

REPO = Path(__file__).resolve().parents[1]
#: modules that make start-up slow; building the parser (what --help needs) imports none of them
HEAVY = ("torch", "numba", "matplotlib", "stable_baselines3", "ray", "sklearn", "tensorboard")


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def every_parser() -> list[tuple[str, argparse.ArgumentParser]]:
    """Every subcommand's parser, and the parser of ``python -m gan_transfer.prior.grid_train``."""
    from gan_transfer.prior import grid_train

    return [*subcommands(build_parser()).items(), ("grid_train", grid_train.build_parser())]


def test_no_arguments_prints_the_help(capsys) -> None:
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: gan-transfer ")
    for name in subcommands(build_parser()):
        assert f"\n    {name}" in out, name


def test_version(capsys) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"gan-transfer {__version__}\n"


@pytest.mark.parametrize("name, parser", every_parser(), ids=[n for n, _ in every_parser()])
def test_every_option_says_what_it_does_and_shows_its_default(name, parser) -> None:
    formatter = argtypes.DefaultsHelpFormatter(prog="x")
    checked = 0
    for action in parser._actions:
        if not action.option_strings or isinstance(action, argparse._HelpAction):
            continue
        flag = action.option_strings[0]
        assert action.help and len(action.help) >= 10, f"{name} {flag} has no help text"
        if action.required:
            continue  # no default to show: the usage line marks it as required
        shown = formatter._get_help_string(action)
        assert argtypes.says_default(shown), f"{name} {flag}: the help does not show the default: {shown!r}"
        if action.default not in (None, False) and not isinstance(action, argparse._StoreTrueAction):
            if "(default: " in shown and "%(default)" not in shown:
                assert argtypes.format_default(action.default) in shown or "," in shown, (name, flag, shown)
        checked += 1
    assert checked >= 1


def test_help_renders_with_defaults(capsys) -> None:
    for name in subcommands(build_parser()):
        assert main([name, "--help"]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: gan-transfer {name} ") and "(default: " in out, name
    assert main(["train-prior", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "the generator's hidden layer widths (default: 256 512 1024)" in out
    assert "(default: off)" in out and "(default: 1000)" in out


def test_building_the_parser_imports_nothing_heavy() -> None:
    code = ("import sys; import gan_transfer.cli as cli; cli.build_parser(); "
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_the_package_keeps_its_exports_and_registers_the_env_without_torch() -> None:
    code = ("import sys, gymnasium as gym, gan_transfer; assert gan_transfer.ENV_ID in gym.registry; "
            "assert 'torch' not in sys.modules; from gan_transfer import QLearning, GANQLearning; "
            "from gan_transfer.prior import PolicyGAN, load_any_prior; "
            "from gan_transfer.benchmark import run_benchmark, PRESETS; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_parser_defaults_are_the_librarys() -> None:
    """The defaults --help shows are the values the code uses (some live in modules --help must not import)."""
    from dataclasses import asdict

    from gan_transfer import cli
    from gan_transfer.benchmark import tune_q
    from gan_transfer.benchmark.tune import PriorTraining
    from gan_transfer.prior import conditional_gan, mixture, networks, policy_gan
    from gan_transfer.prior.grid_data import TRAIN_SIZES

    assert (cli.TUNE_BASELINES_N_MAPS, cli.TUNE_BASELINES_SEEDS) == (tune_q.N_MAPS, tune_q.SEEDS)
    training = asdict(PriorTraining())
    from gan_transfer.prior import defaults

    assert {k: training[k] for k in defaults.CONDITIONAL_TRAINING} == defaults.CONDITIONAL_TRAINING
    assert tuple(training["generator_hidden"]) == conditional_gan.GENERATOR_HIDDEN
    assert tuple(training["discriminator_hidden"]) == conditional_gan.DISCRIMINATOR_HIDDEN
    assert training["z_dim"] == conditional_gan.Z_DIM
    parsers = subcommands(build_parser())
    defaults_of = {name: {a.dest: a.default for a in p._actions} for name, p in parsers.items()}
    assert defaults_of["train-prior"]["generator_hidden"] == list(networks.GENERATOR_HIDDEN)
    assert defaults_of["train-prior"]["z_dim"] == networks.Z_DIM
    assert defaults_of["train-prior"]["batch_size"] == policy_gan.DEFAULT_BATCH_SIZE
    assert defaults_of["train-mixture-prior"]["reg_covar"] == mixture.DEFAULT_REG_COVAR
    assert defaults_of["train-any-size-prior"]["sizes"] == TRAIN_SIZES
    for key in ("epochs", "batch_size", "learning_rate", "val_fraction", "masks_per_map", "z_dim"):
        assert defaults_of["tune"][key] == defaults_of["train-conditional-prior"][key] == training[key], key
    assert defaults_of["tune"]["threads"] == training["threads"]


def test_info_lists_the_shipped_priors(capsys) -> None:
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    section = out[out.index("shipped priors"):]
    for name, sizes in (("default", "4x4 only"), ("conditional", "any n x n"), ("conditional_4x4", "4x4 only")):
        line = next(line for line in section.splitlines() if line.split()[:1] == [name])
        assert sizes in line and "KiB" in line and "sha256" in line, line
    assert "cond_any" in section and "cond_pull" in section


def _result(zero_maps: int):
    from gan_transfer.prior.verify import VerifyResult

    return VerifyResult(n_test_maps=10, n_samples=5, d_train=0.5, d_test=0.5, d_half_trained=0.4, d_random=0.1,
                        d_generated=0.5, solve_q_learning_generated=3, solve_q_learning_random=1,
                        q_learning_zero_maps=zero_maps, solve_q_learning_nonzero_generated=2,
                        solve_q_learning_nonzero_random=0, solve_optimum_generated=2, solve_optimum_random=0,
                        best_generated=0.5, best_random=0.1, mean_optimum=0.7, mean_q_learning=0.6,
                        extra={"half_trained_episodes": 5000, "mean_half_trained": 0.3, "mean_generated": 0.2,
                               "mean_random": 0.05, "tables": "value-iteration"})


def test_verify_report_prints_the_degenerate_note_only_when_it_applies() -> None:
    from gan_transfer.prior.verify import format_report

    without = format_report(_result(0))
    assert "degenerate" not in without and "maps scoring > 0" not in without
    assert "meaningful versions" in without
    with_zero = format_report(_result(3))
    assert "(degenerate: 3 of 10 test maps" in with_zero and "maps scoring > 0" in with_zero


def test_verify_progress_names_each_stage() -> None:
    from gan_transfer.prior.verify import stage_printer

    stream = io.StringIO()
    report = stage_printer(stream)
    report("sampling 5 tables")
    report("done")
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and lines[0].startswith("verify-prior [") and lines[0].endswith("s] sampling 5 tables")
