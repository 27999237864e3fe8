"""Shared test set-up: headless rendering for pygame, one torch thread for the prior tests, and the benchmark's jobs
in the test's own process unless a test names its workers."""

import os

import pytest
import torch

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny networks: one thread is faster, and two threads on a busy 2-core machine are far slower.

    Modules that train or load priors use it with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(autouse=True)
def benchmark_jobs_in_this_process(monkeypatch):
    """The benchmark's default pool has a worker per core; a test that does not name ``workers`` runs its jobs in its
    own process (spawning workers costs seconds a test; the pool's own tests pass ``workers=2``)."""
    from gan_transfer.benchmark import executor

    monkeypatch.setattr(executor, "default_workers", lambda: 1)
