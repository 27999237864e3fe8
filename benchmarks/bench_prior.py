"""Speed of the Policy GAN prior: training epochs and the batched discriminator gradient.

Targets: 1,000 epochs on the ~3,060 train tables in at most 5 minutes on the 2-core CPU;
``grad`` on 765 tables within 1.3x of a bare torch forward and backward of the same network with
fresh weights, timed in the same run (median of 15 calls each, interleaved). A trained
discriminator saturates and its backward pass carries subnormal floats, which the CPU handles in
microcode; ``grad`` flushes them to zero during the call (``policy_gan.flush_subnormals``), and the
script also times the trained prior's backward without that. Each figure is printed beside the same
work done one table at a time, measured in the same run:

- training: ``fit`` at the default batch size and at the prototype's batch 64, and with batch 2 (the
  smallest that BatchNorm can train on: "one table at a time" for a GAN with BatchNorm), each timed
  over a few epochs and extrapolated to 1,000;
- gradient: one batched ``grad`` call on 765 tables against 765 single-table ``grad`` calls (torch)
  and 765 single-table calls of the numpy path the agents use.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_prior.py [--dataset runs/dataset/4x4] [--threads 1]
[--full] [--grad-only]``. Without a dataset the tables are uniform random (the time of an epoch does not
depend on the values; on them the trained discriminator saturates, as it does on learning agents' tables).
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from gan_transfer.prior import PolicyGAN, load_prior
from gan_transfer.prior.checkpoint import checkpoint_paths
from gan_transfer.prior.policy_gan import DEFAULT_BATCH_SIZE, default_prior_path


def _tables(dataset: str | None) -> tuple[np.ndarray, np.ndarray, str]:
    if dataset and Path(dataset).exists():
        from gan_transfer.dataset import load_dataset

        ds = load_dataset(dataset)
        return ds.q_tables[ds.train_idx], ds.q_tables[ds.test_idx], f"dataset {dataset}"
    rng = np.random.default_rng(0)
    return rng.random((3063, 16, 4)), rng.random((765, 16, 4)), "uniform random tables (no dataset found)"


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_training(train: np.ndarray, epochs: int, repeats: int) -> None:
    print(f"training: {len(train)} train tables, thesis architecture, seconds per 1,000 epochs (extrapolated)")
    rows = []
    for batch, n_tables, n_epochs in ((DEFAULT_BATCH_SIZE, len(train), epochs), (64, len(train), epochs), (2, 256, 1)):
        subset = train[:n_tables]

        def run(batch: int = batch, subset: np.ndarray = subset, n_epochs: int = n_epochs) -> None:
            PolicyGAN().fit(subset, epochs=n_epochs, batch_size=batch, seed=0)

        run()  # warm-up: first Adam construction imports torch._dynamo
        per_epoch = _median_time(run, repeats) / n_epochs * (len(train) / n_tables)
        rows.append((batch, per_epoch))
    base = rows[-1][1]
    for batch, per_epoch in rows:
        label = "one table at a time (batch 2)" if batch == 2 else f"batch {batch}"
        print(
            f"  {label:<32} {per_epoch * 1000:9.1f} ms/epoch  {per_epoch * 1000 / 60:7.2f} min/1000 epochs"
            f"  {base / per_epoch:6.1f}x vs batch 2"
        )


def _bare_backward(network: torch.nn.Module, prior: PolicyGAN, q: torch.Tensor) -> Callable[[], torch.Tensor]:
    """A plain torch forward and backward of ``network`` (the same scaling and loss as ``grad_torch``)."""
    mid, half = 0.5 * (prior.q_high + prior.q_low), 0.5 * (prior.q_high - prior.q_low)

    def run() -> torch.Tensor:
        x = q.detach().requires_grad_(True)
        d = torch.sigmoid(network(((x - mid) / half).reshape(len(x), -1)))
        (g,) = torch.autograd.grad((1.0 - d).square().sum(), x)
        return g

    return run


def _interleaved_medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median seconds of each function, the calls interleaved so that machine load hits all alike."""
    for fn in fns.values():
        fn()  # warm-up
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def bench_grad(prior: PolicyGAN, tables: np.ndarray, repeats: int) -> None:
    n = len(tables)
    print(f"gradient dL/dQ, loss (1-D)^2, on {n} tables, median of {repeats} interleaved calls; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    t_tensor = torch.as_tensor(tables, dtype=torch.float32, device=prior.device)
    fresh = copy.deepcopy(prior.discriminator)
    for module in fresh.modules():
        if isinstance(module, torch.nn.Linear):
            module.reset_parameters()  # fresh weights: nothing saturates
    d = prior.score(tables)
    g = prior.grad_torch(t_tensor)
    g_raw = _bare_backward(prior.discriminator, prior, t_tensor)()
    tiny = torch.finfo(torch.float32).tiny
    print(f"  trained D on these tables: median {np.median(d):.3g}; gradient entries below 2**-126 without "
          f"flushing: {float(((g_raw != 0) & (g_raw.abs() < tiny)).float().mean()):.1%}, largest |change| from "
          f"flushing {float((g - g_raw).abs().max()):.2e} (largest entry {float(g_raw.abs().max()):.2e})")
    medians = _interleaved_medians({
        "grad": lambda: prior.grad(tables),
        "grad_torch": lambda: prior.grad_torch(t_tensor),
        "bare": _bare_backward(fresh, prior, t_tensor),
        "bare_trained": _bare_backward(prior.discriminator, prior, t_tensor),
    }, repeats)
    bare = medians["bare"]
    for label, key in (
        ("bare forward+backward, fresh weights", "bare"),
        ("bare forward+backward, trained weights", "bare_trained"),
        ("batched grad_torch (tensor in/out)", "grad_torch"),
        ("batched grad (numpy in/out)", "grad"),
    ):
        t = medians[key]
        print(f"  {label:<40} {t * 1000:9.2f} ms  {t / bare:5.2f}x the bare fresh one  ({t / n * 1e6:.1f} us/table)")
    print(f"  grad_torch / bare fresh: {medians['grad_torch'] / bare:.2f}x; grad / bare fresh: "
          f"{medians['grad'] / bare:.2f}x (target <= 1.3x)")
    nd = prior.numpy_discriminator()
    single = {
        f"{n} single-table torch grad calls": _median_time(lambda: [prior.grad(q) for q in tables], 3),
        f"{n} single-table numpy grad calls": _median_time(lambda: [nd.grad(q) for q in tables], 3),
    }
    for label, t in single.items():
        print(f"  {label:<40} {t * 1000:9.2f} ms  {t / medians['grad']:5.1f}x one batched grad call")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="runs/dataset/4x4")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--epochs", type=int, default=3, help="epochs timed per training measurement")
    parser.add_argument("--repeats", type=int, default=3, help="training repeats (median)")
    parser.add_argument("--full", action="store_true", help="also time one full 1,000-epoch fit")
    parser.add_argument("--grad-only", action="store_true", help="time the gradient only (no training)")
    parser.add_argument("--grad-repeats", type=int, default=15, help="calls per gradient measurement (median)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    train, test, source = _tables(args.dataset)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; tables from {source}")
    has_default = checkpoint_paths(default_prior_path())[0].is_file()
    prior = load_prior("default") if has_default else PolicyGAN()
    print(f"gradient timed on {'the shipped default prior' if has_default else 'a freshly initialised prior'}")
    bench_grad(prior, test[:765], repeats=args.grad_repeats)
    if args.grad_only:
        return
    bench_training(train, args.epochs, args.repeats)
    if args.full:
        t0 = time.perf_counter()
        PolicyGAN().fit(train, epochs=1000, batch_size=DEFAULT_BATCH_SIZE, seed=0)
        print(f"full fit: 1,000 epochs, batch {DEFAULT_BATCH_SIZE}: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
