"""The batched discriminator gradient: subnormal floats flushed to zero during the call only."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gan_transfer.prior import PolicyGAN
from gan_transfer.prior.policy_gan import _flushes_subnormals, flush_subnormals

TINY = 2.0**-126  # the smallest normal float32


def raw_grad(prior: PolicyGAN, q: torch.Tensor) -> torch.Tensor:
    """grad_torch's computation without flushing."""
    x = q.detach().requires_grad_(True)
    d = torch.sigmoid(prior.logit_torch(x))
    (g,) = torch.autograd.grad((1.0 - d).square().sum(), x)
    return g


@pytest.fixture
def prior() -> PolicyGAN:
    return PolicyGAN(size=4, generator_hidden=(16,), discriminator_hidden=(32, 16), z_dim=4, seed=0)


@pytest.fixture
def tables() -> torch.Tensor:
    return torch.as_tensor(np.random.default_rng(0).uniform(0, 1, (64, 16, 4)), dtype=torch.float32)


def test_a_saturated_gradient_is_flushed_and_the_setting_restored(prior, tables):
    if not torch.set_flush_denormal(False):
        pytest.skip("this CPU has no flush-to-zero mode")
    with torch.no_grad():
        prior.discriminator.linear_layers()[-1].bias.fill_(-88.0)  # D ~ 6e-39: the backward is all subnormal
    raw = raw_grad(prior, tables)
    assert raw.abs().max() < TINY and (raw != 0).any()
    flushed = prior.grad_torch(tables)
    assert torch.count_nonzero(flushed) == 0  # entries below 2**-126 come out as 0
    assert not _flushes_subnormals()  # off again after the call
    np.testing.assert_array_equal(prior.grad(tables.numpy()), 0.0)


def test_a_normal_gradient_is_unchanged(prior, tables):
    g = prior.grad_torch(tables)
    assert g.abs().max() > 1e-3
    torch.testing.assert_close(g, raw_grad(prior, tables), rtol=0, atol=TINY)


def test_a_mode_switched_on_by_the_caller_stays_on():
    if not torch.set_flush_denormal(True):
        pytest.skip("this CPU has no flush-to-zero mode")
    try:
        with flush_subnormals():
            assert _flushes_subnormals()
        assert _flushes_subnormals()
    finally:
        torch.set_flush_denormal(False)
    with flush_subnormals("meta"):  # another device: nothing to do
        assert not _flushes_subnormals()
