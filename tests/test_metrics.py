"""Transfer metrics on hand-made curves with known answers."""

import numpy as np
import pytest

from gan_transfer.benchmark import metrics as m

T = np.array([0.0, 1000.0, 2000.0, 3000.0, 4000.0])


def test_auc_known_values():
    flat = np.full(5, 0.5)
    ramp = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    assert m.area_under_curve(T, flat) == pytest.approx(2.0)  # 0.5 x 4k timesteps
    assert m.area_under_curve(T, ramp) == pytest.approx(2.0)  # triangle 4 x 1 / 2
    batch = m.area_under_curve(T, np.stack([flat, ramp, 2 * ramp]))
    np.testing.assert_allclose(batch, [2.0, 2.0, 4.0])
    assert m.area_under_curve(np.arange(0, 200_001, 5000.0), np.full(41, 0.5)) == pytest.approx(100.0)


def test_regret_against_each_maps_optimum():
    y = np.array([[0.0, 0.25, 0.5, 0.75, 1.0], [0.5] * 5])
    regret = m.cumulative_regret(T, y, optimum=np.array([1.0, 0.5]))
    np.testing.assert_allclose(regret, [2.0, 0.0])
    with pytest.raises(ValueError, match="one value per map"):
        m.cumulative_regret(T, y, optimum=np.array([1.0]))


def test_jumpstart_asymptote_fraction_ratio():
    y = np.array([0.3, 0.4, 0.5, 0.6, 0.6])
    base = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    assert m.jumpstart(y, base) == pytest.approx(0.2)
    assert m.asymptotic_performance(y) == pytest.approx(0.6)
    assert m.asymptotic_performance(base, tail=2) == pytest.approx(0.45)
    with pytest.raises(ValueError, match="tail"):
        m.asymptotic_performance(y, tail=6)
    np.testing.assert_allclose(m.fraction_of_optimum(np.array([0.2, 0.3]), np.array([0.4, 0.3])), [0.5, 1.0])
    assert m.transfer_ratio(3.0, 2.0) == pytest.approx(1.5)
    with pytest.raises(ValueError, match="positive"):
        m.fraction_of_optimum(np.array([0.1]), np.array([0.0]))


def test_time_to_threshold_interpolates_and_censors():
    ramp = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    times, cens = m.time_to_threshold(T, ramp, 0.32)
    assert times == pytest.approx(1000.0 + 1000.0 * 0.07 / 0.25)
    assert not cens
    times, cens = m.time_to_threshold(T, ramp, 0.5)  # exactly on a grid point
    assert times == pytest.approx(2000.0) and not cens
    times, cens = m.time_to_threshold(T, np.full(5, 0.9), 0.5)  # already above at the start
    assert times == 0.0 and not cens
    times, cens = m.time_to_threshold(T, np.full(5, 0.1), 0.5)
    assert times == 4000.0 and cens
    # a curve that dips after crossing keeps its first crossing
    times, cens = m.time_to_threshold(T, np.array([[0.0, 0.6, 0.1, 0.1, 0.1], [0.0] * 5]), 0.3)
    np.testing.assert_allclose(times, [500.0, 4000.0])
    np.testing.assert_array_equal(cens, [False, True])


def test_bad_grids_raise():
    with pytest.raises(ValueError, match="increasing"):
        m.area_under_curve(np.array([0.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="points"):
        m.area_under_curve(T, np.zeros(4))


def test_bootstrap_constant_data_has_zero_width():
    x = np.full((10, 3), 2.0)
    iv = m.bootstrap_mean(x, n_boot=200, rng=1)
    assert (iv.value, iv.low, iv.high) == (2.0, 2.0, 2.0)
    diff = m.bootstrap_difference(x + 1.0, x, n_boot=200, rng=1)
    assert diff.value == pytest.approx(1.0) and diff.low == pytest.approx(1.0) and diff.excludes(0.0)
    assert m.bootstrap_ratio(2 * x, x, n_boot=50).value == pytest.approx(2.0)


def test_bootstrap_is_paired_by_map():
    # maps differ wildly, but the method is the baseline plus a constant: a paired interval is exact
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 1, size=(50, 5))
    diff = m.bootstrap_difference(base + 0.01, base, n_boot=500, rng=2)
    assert diff.low == pytest.approx(0.01) and diff.high == pytest.approx(0.01)
    unpaired_spread = m.bootstrap_mean(base, n_boot=500, rng=2)
    assert unpaired_spread.high - unpaired_spread.low > 0.05


def test_bootstrap_interval_covers_mean_of_noisy_data():
    rng = np.random.default_rng(3)
    x = rng.normal(1.0, 0.5, size=(200, 5))
    iv = m.bootstrap_mean(x, n_boot=1000, rng=4)
    assert iv.low < x.mean() < iv.high
    assert iv.low < 1.0 < iv.high
    assert f"{iv:.2f}".startswith(f"{x.mean():.2f} [")


def test_bootstrap_threshold_time_and_band():
    curves = np.broadcast_to(np.array([0.0, 0.25, 0.5, 0.75, 1.0]), (4, 3, 5))
    iv, cens = m.bootstrap_threshold_time(T, curves, 0.5, n_boot=100)
    assert iv.value == pytest.approx(2000.0) and not cens and iv.low == pytest.approx(2000.0)
    iv, cens = m.bootstrap_threshold_time(T, curves * 0.1, 0.5, n_boot=100)
    assert cens and iv.value == 4000.0
    mean, lo, hi = m.seed_band(curves)
    np.testing.assert_allclose(mean, curves[0, 0])
    np.testing.assert_allclose(lo, mean)
    noisy = curves + np.random.default_rng(0).normal(0, 0.1, size=curves.shape)
    mean, lo, hi = m.seed_band(noisy)
    assert np.all(lo < mean) and np.all(mean < hi)


def test_misaligned_arrays_raise():
    with pytest.raises(ValueError, match="aligned"):
        m.bootstrap_difference(np.zeros((3, 2)), np.zeros((4, 2)))
