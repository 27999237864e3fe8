"""Shared test set-up: headless rendering for pygame, and one torch thread for the prior tests."""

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
