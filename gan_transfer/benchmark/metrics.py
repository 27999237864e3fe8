"""Transfer metrics (Taylor & Stone 2009) on learning curves, and intervals bootstrapped over maps x seeds.

A learning curve is a value sampled on an evaluation grid ``t`` (timesteps, increasing, usually
starting at 0): ``y[..., T]``. The benchmark stores curves as ``[n_maps, n_seeds, T]`` so that a
method and its baseline are paired by map (and by seed index): every bootstrap replicate draws
maps and seeds with replacement and applies the *same* draw to both.

Units: areas are in (curve unit) x 1,000 timesteps, by the trapezoid rule over the grid, so a
success curve at 0.5 for 200k timesteps has area 100.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Areas are reported per this many timesteps.
AREA_UNIT = 1000.0
#: the fewest runs (maps x seeds) the reports give a bootstrap interval for: with fewer, a percentile interval
#: is little more than the range of the runs, so it is reported as ``n/a (<n> runs)``
MIN_INTERVAL_RUNS = 5


def _check_grid(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"evaluation grid must be a non-empty 1-D array, got shape {t.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("evaluation grid must be strictly increasing")
    if y.shape[-1:] != t.shape:
        raise ValueError(f"curves have {y.shape[-1] if y.ndim else 0} points, the grid has {t.size}")
    return t, y


def area_under_curve(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Area under each curve by the trapezoid rule over the grid, in (unit) x 1k timesteps.

    :param t: ``[T]`` evaluation timesteps.
    :param y: ``[..., T]`` curves.
    :return: ``[...]`` areas.
    """
    t, y = _check_grid(t, y)
    if t.size == 1:
        return np.zeros(y.shape[:-1])
    return np.trapezoid(y, t, axis=-1) / AREA_UNIT


def cumulative_regret(t: np.ndarray, y: np.ndarray, optimum: np.ndarray) -> np.ndarray:
    """Area between each map's exact optimum and its curve, in (unit) x 1k timesteps.

    :param t: ``[T]`` evaluation timesteps.
    :param y: ``[n_maps, ..., T]`` curves.
    :param optimum: ``[n_maps]`` exact optimum of each map (same unit as ``y``).
    :return: ``[n_maps, ...]`` regrets.
    """
    t, y = _check_grid(t, y)
    opt = np.asarray(optimum, dtype=np.float64)
    if opt.shape != y.shape[:1]:
        raise ValueError(f"optimum has shape {opt.shape}, expected ({y.shape[0]},): one value per map")
    opt = opt.reshape(opt.shape + (1,) * (y.ndim - 1))
    return area_under_curve(t, opt - y)


def initial_performance(y: np.ndarray) -> np.ndarray:
    """The curve's first point (before any learning when the grid starts at 0)."""
    return np.asarray(y, dtype=np.float64)[..., 0]


def jumpstart(y: np.ndarray, y_baseline: np.ndarray) -> np.ndarray:
    """Initial performance of a method minus that of its baseline, pair by pair."""
    return initial_performance(y) - initial_performance(y_baseline)


def asymptotic_performance(y: np.ndarray, tail: int = 1) -> np.ndarray:
    """Mean of the last ``tail`` points of each curve.

    :param y: ``[..., T]`` curves.
    :param tail: number of final grid points averaged (1: the final value).
    :return: ``[...]``.
    """
    y = np.asarray(y, dtype=np.float64)
    if not 1 <= int(tail) <= y.shape[-1]:
        raise ValueError(f"tail is {tail}; expected 1 to {y.shape[-1]} (the number of grid points)")
    return y[..., -int(tail) :].mean(axis=-1)


def fraction_of_optimum(y: np.ndarray, optimum: np.ndarray) -> np.ndarray:
    """Per-map ratio of a value to that map's exact optimum (average these ratios, not the values).

    :param y: ``[n_maps, ...]`` values.
    :param optimum: ``[n_maps]`` positive optima.
    """
    y = np.asarray(y, dtype=np.float64)
    opt = np.asarray(optimum, dtype=np.float64)
    if opt.shape != y.shape[:1]:
        raise ValueError(f"optimum has shape {opt.shape}, expected ({y.shape[0]},): one value per map")
    if np.any(opt <= 0):
        raise ValueError("every optimum must be positive to take a fraction of it")
    return y / opt.reshape(opt.shape + (1,) * (y.ndim - 1))


def transfer_ratio(area: np.ndarray | float, area_baseline: np.ndarray | float) -> np.ndarray:
    """Ratio of a method's area under the curve to its baseline's (1: no transfer effect)."""
    base = np.asarray(area_baseline, dtype=np.float64)
    if np.any(base == 0):
        raise ValueError("baseline area is zero; the transfer ratio is undefined")
    return np.asarray(area, dtype=np.float64) / base


def time_to_threshold(t: np.ndarray, y: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """First time each curve reaches ``threshold``, linearly interpolated between grid points.

    A curve that never reaches the threshold is censored at the budget (the last grid point).

    :param t: ``[T]`` evaluation timesteps.
    :param y: ``[..., T]`` curves.
    :param threshold: the level.
    :return: ``(times, censored)``, both ``[...]``; censored times equal ``t[-1]``.
    """
    t, y = _check_grid(t, y)
    above = y >= threshold
    crossed = above.any(axis=-1)
    first = np.argmax(above, axis=-1)
    prev = np.maximum(first - 1, 0)
    y1 = np.take_along_axis(y, first[..., None], -1)[..., 0]
    y0 = np.take_along_axis(y, prev[..., None], -1)[..., 0]
    t1, t0 = t[first], t[prev]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(y1 > y0, (threshold - y0) / (y1 - y0), 1.0)
    times = np.where(first == 0, t[0], t0 + np.clip(frac, 0.0, 1.0) * (t1 - t0))
    times = np.where(crossed, times, t[-1])
    return times, ~crossed


@dataclass(frozen=True)
class Interval:
    """A point estimate with a percentile bootstrap interval.

    :param value: the estimate (NaN where it is undefined, e.g. a ratio to a mean of 0).
    :param low: the interval's lower end (NaN where it was not computed).
    :param high: its upper end.
    :param reason: why the interval, or the value, could not be computed (``None``: both were); printed
        instead of NaN.
    """

    value: float
    low: float
    high: float
    reason: str | None = None

    @property
    def computed(self) -> bool:
        """Whether the value and both ends are finite numbers."""
        return self.reason is None and bool(np.isfinite([self.value, self.low, self.high]).all())

    def excludes(self, x: float = 0.0) -> bool:
        """Whether ``x`` lies outside the interval (``False`` when there is none)."""
        return self.computed and not (self.low <= x <= self.high)

    def __format__(self, spec: str) -> str:
        spec = spec or ".3f"
        why = self.reason or "undefined"
        if not np.isfinite(self.value):
            return f"n/a ({why})"
        if not self.computed:
            return f"{self.value:{spec}} [n/a ({why})]"
        return f"{self.value:{spec}} [{self.low:{spec}}, {self.high:{spec}}]"


def bootstrap_weights(
    n_maps: int, n_seeds: int, n_boot: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Counts of maps and of seeds drawn with replacement, one row per replicate.

    :return: ``(map_counts [n_boot, n_maps], seed_counts [n_boot, n_seeds])``.
    """
    if n_maps < 1 or n_seeds < 1 or n_boot < 1:
        raise ValueError(f"need at least one map, seed and replicate; got {n_maps}, {n_seeds}, {n_boot}")
    wm = rng.multinomial(n_maps, np.full(n_maps, 1.0 / n_maps), size=n_boot).astype(np.float64)
    ws = rng.multinomial(n_seeds, np.full(n_seeds, 1.0 / n_seeds), size=n_boot).astype(np.float64)
    return wm, ws


def resampled_means(x: np.ndarray, wm: np.ndarray, ws: np.ndarray) -> np.ndarray:
    """Mean over maps x seeds of ``x [n_maps, n_seeds, ...]`` under each replicate's counts.

    :return: ``[n_boot, ...]``.
    """
    x = np.asarray(x, dtype=np.float64)
    total = wm.sum(axis=1) * ws.sum(axis=1)
    out = np.einsum("bm,bs,ms...->b...", wm, ws, x)
    return out / total.reshape(total.shape + (1,) * (out.ndim - 1))


def _interval(point: float, reps: np.ndarray, level: float) -> Interval:
    nan = float("nan")
    if not np.isfinite(point):  # e.g. a ratio to a reference whose mean is 0
        return Interval(nan, nan, nan, "undefined")
    bad = int(np.count_nonzero(~np.isfinite(reps)))
    if bad:  # e.g. a ratio to a reference that is 0 in some resamples: the interval is unbounded
        return Interval(float(point), nan, nan, f"undefined in {bad}/{reps.size} resamples")
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(reps, [alpha, 1.0 - alpha])
    return Interval(float(point), float(lo), float(hi))


def bootstrap_statistic(
    arrays: list[np.ndarray],
    statistic: Callable[..., np.ndarray],
    n_boot: int = 2000,
    level: float = 0.95,
    rng: np.random.Generator | int = 0,
    min_runs: int = 1,
) -> Interval:
    """Percentile interval of ``statistic(mean_1, mean_2, ...)``, where ``mean_i`` is the mean of
    ``arrays[i] [n_maps, n_seeds, ...]`` over maps x seeds, resampled jointly (paired).

    :param arrays: aligned arrays (same maps in the same order, same number of seeds).
    :param statistic: vectorised over a leading replicate axis: gets ``[n_boot, ...]`` means.
    :param n_boot: replicates.
    :param level: coverage of the interval.
    :param rng: generator or seed of the resampling.
    :param min_runs: below this many runs (maps x seeds) no interval is computed: the result says so in its
        ``reason`` (the reports use :data:`MIN_INTERVAL_RUNS`).
    :return: the statistic on the full data, with its interval (or the reason it has none).
    """
    if not arrays:
        raise ValueError("no arrays to bootstrap")
    shape = np.shape(arrays[0])[:2]
    if len(shape) < 2:
        raise ValueError(f"arrays must be [n_maps, n_seeds, ...], got shape {np.shape(arrays[0])}")
    for a in arrays:
        if np.shape(a)[:2] != shape:
            raise ValueError(f"arrays are not aligned: {np.shape(a)[:2]} vs {shape} (maps, seeds)")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level is {level}; expected a value in (0, 1)")
    rng = np.random.default_rng(rng)
    point = statistic(*[np.asarray(a, dtype=np.float64).mean(axis=(0, 1))[None] for a in arrays])[0]
    n_runs = int(shape[0]) * int(shape[1])
    if n_runs < int(min_runs):
        nan = float("nan")
        if not np.isfinite(point):
            return Interval(nan, nan, nan, "undefined")
        return Interval(float(point), nan, nan, f"{n_runs} run{'s' if n_runs != 1 else ''}")
    wm, ws = bootstrap_weights(shape[0], shape[1], int(n_boot), rng)
    reps = statistic(*[resampled_means(a, wm, ws) for a in arrays])
    return _interval(float(point), np.asarray(reps, dtype=np.float64), level)


def bootstrap_mean(x: np.ndarray, **kwargs) -> Interval:
    """Mean of ``x [n_maps, n_seeds]`` with its interval over maps x seeds."""
    return bootstrap_statistic([x], lambda m: m, **kwargs)


def bootstrap_difference(x: np.ndarray, x_baseline: np.ndarray, **kwargs) -> Interval:
    """Mean of ``x - x_baseline`` (paired by map and seed) with its interval."""
    return bootstrap_statistic([x, x_baseline], lambda a, b: a - b, **kwargs)


def bootstrap_ratio(x: np.ndarray, x_baseline: np.ndarray, **kwargs) -> Interval:
    """Ratio of means ``mean(x) / mean(x_baseline)`` (paired) with its interval (none, with the reason, where the
    baseline's mean is 0 in the data or in some resamples)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        iv = bootstrap_statistic([x, x_baseline], lambda a, b: a / b, **kwargs)
    if not np.isfinite(iv.value) and float(np.mean(x_baseline)) == 0.0:
        return Interval(iv.value, iv.low, iv.high, "the reference's mean is 0")
    if iv.reason is not None and iv.reason.startswith("undefined in"):
        return Interval(iv.value, iv.low, iv.high, iv.reason.replace("undefined", "reference 0", 1))
    return iv


def bootstrap_threshold_time(
    t: np.ndarray, curves: np.ndarray, threshold: float, **kwargs
) -> tuple[Interval, bool]:
    """Time at which the mean curve over maps x seeds reaches ``threshold``, with its interval.

    :param curves: ``[n_maps, n_seeds, T]``.
    :return: the interval (censored replicates count as the budget) and whether the point estimate
        is censored.
    """
    t = np.asarray(t, dtype=np.float64)
    times, censored = time_to_threshold(t, np.asarray(curves, dtype=np.float64).mean(axis=(0, 1)), threshold)
    interval = bootstrap_statistic([curves], lambda m: time_to_threshold(t, m, threshold)[0], **kwargs)
    return interval, bool(censored)


def bootstrap_band(curves: np.ndarray, n_boot: int = 1000, level: float = 0.95, rng: np.random.Generator | int = 0,
                   bounds: tuple[float, float] | None = None, min_runs: int = MIN_INTERVAL_RUNS
                   ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The mean curve over maps x seeds and, at every grid point, the percentile bootstrap interval of that mean
    (maps and seeds resampled, as every other interval), clipped to ``bounds``.

    :param curves: ``[n_maps, n_seeds, T]``.
    :param n_boot: replicates.
    :param level: coverage.
    :param rng: generator or seed of the resampling.
    :param bounds: the range the curve can take (e.g. ``(0, 1)`` for a success probability); ``None``: unclipped.
    :param min_runs: below this many runs (maps x seeds) no band: ``(mean, None, None)``.
    :return: ``(mean [T], low [T], high [T])``.
    """
    y = np.asarray(curves, dtype=np.float64)
    if y.ndim != 3:
        raise ValueError(f"curves must be [n_maps, n_seeds, T], got shape {y.shape}")
    mean = y.mean(axis=(0, 1))
    if y.shape[0] * y.shape[1] < int(min_runs):
        return mean, None, None
    wm, ws = bootstrap_weights(y.shape[0], y.shape[1], int(n_boot), np.random.default_rng(rng))
    reps = resampled_means(y, wm, ws)  # [B, T]
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(reps, [alpha, 1.0 - alpha], axis=0)
    if bounds is not None:
        lo, hi = np.clip(lo, *bounds), np.clip(hi, *bounds)
    return mean, lo, hi


def seed_band(curves: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean curve over maps, then mean and t-interval over seeds.

    :param curves: ``[n_maps, n_seeds, T]``.
    :return: ``(mean [T], low [T], high [T])``; with one seed the band is the mean itself.
    """
    from scipy import stats

    per_seed = np.asarray(curves, dtype=np.float64).mean(axis=0)  # [S, T]
    mean = per_seed.mean(axis=0)
    n = per_seed.shape[0]
    if n < 2:
        return mean, mean.copy(), mean.copy()
    half = stats.t.ppf(0.5 + level / 2.0, n - 1) * per_seed.std(axis=0, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half
