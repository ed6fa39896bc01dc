"""Statistics of the report: Wilson intervals, Fisher and Mann-Whitney tests, percentile bands,
plateau times, skewness, histogram distances. Pure functions of numbers; no plotting, no files."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as _st


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of a binomial proportion k/n; (nan, nan) when n == 0."""
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    z = float(_st.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> tuple[float, float]:
    """Two-sided Fisher exact test of k1/n1 vs k2/n2: (odds ratio, p); (nan, nan) if a group is empty."""
    if n1 <= 0 or n2 <= 0:
        return (math.nan, math.nan)
    res = _st.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="two-sided")
    return (float(res.statistic), float(res.pvalue))


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Mann-Whitney U p-value of two samples (NaNs dropped); nan if either is empty."""
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if x.size == 0 or y.size == 0:
        return math.nan
    if np.unique(np.concatenate([x, y])).size == 1:
        return 1.0  # all values tied: no evidence of a difference
    return float(_st.mannwhitneyu(x, y, alternative="two-sided").pvalue)


def quartiles(values: Sequence[float]) -> tuple[float, float, float, int]:
    """(25th percentile, median, 75th percentile, n) of the finite values (linear interpolation)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan, 0)
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return (float(q25), float(q50), float(q75), int(v.size))


def median_interval(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float]:
    """Distribution-free interval of the median from order statistics (binomial); (min, max) when n < 6.

    The interval [x_(k), x_(n-k+1)] of the sorted finite values with the largest k whose coverage
    1 - 2 P(Bin(n, 1/2) <= k - 1) is still >= ``confidence``; with fewer than 6 values no pair
    reaches 95 %, and the whole range is returned. NaNs when there are no values.
    """
    v = np.sort(_finite(values))
    n = v.size
    if n == 0:
        return (math.nan, math.nan)
    alpha = 1.0 - confidence
    k = 0
    for j in range(1, n // 2 + 1):
        if 2.0 * _st.binom.cdf(j - 1, n, 0.5) <= alpha + 1e-12:
            k = j
    if k == 0:
        return (float(v[0]), float(v[-1]))
    return (float(v[k - 1]), float(v[n - k]))


def median_range(values: Sequence[float]) -> tuple[float, float, float, int]:
    """(median, min, max, n) of the finite values; nans and n = 0 when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan, 0)
    return (float(np.median(v)), float(v.min()), float(v.max()), int(v.size))


def band(df: pd.DataFrame, by: list[str], x: str, y: str) -> pd.DataFrame:
    """Median and 25th-75th percentile of ``y`` across rows per ``by`` + ``x`` group.

    NaN values of ``y`` are left out (e.g. a run with no successful reach has no time to target);
    ``n`` counts the rows of the group, ``n_value`` those with a value. Columns:
    by..., x, median, q25, q75, n, n_value. Rows are sorted by ``by`` and ``x``.
    """
    cols = [*by, x, "median", "q25", "q75", "n", "n_value"]
    if df.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for key, part in df.groupby([*by, x], sort=True):
        q25, q50, q75, n_value = quartiles(part[y].to_numpy(dtype=float))
        rows.append({**dict(zip([*by, x], key)), "median": q50, "q25": q25, "q75": q75,
                     "n": int(len(part)), "n_value": n_value})
    return pd.DataFrame(rows, columns=cols)


def plateau_time(minutes: Sequence[float], values: Sequence[float], fraction: float = 0.95) -> float:
    """First time [min] at which a curve reaches ``fraction`` of its final value.

    The curve is sorted by time; NaN points are ignored. Returns nan when fewer than two finite
    points exist or the final value is not positive (a curve that ends at 0 has no plateau).
    """
    t = np.asarray(minutes, dtype=float)
    v = np.asarray(values, dtype=float)
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.size < 2:
        return math.nan
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    final = v[-1]
    if not final > 0:
        return math.nan
    hit = np.nonzero(v >= fraction * final - 1e-12)[0]
    return float(t[hit[0]])


def _finite(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def hodges_lehmann(a: Sequence[float], b: Sequence[float]) -> float:
    """Hodges-Lehmann shift of ``a`` over ``b``: median of all pairwise differences a_i - b_j (NaNs dropped)."""
    x, y = _finite(a), _finite(b)
    if x.size == 0 or y.size == 0:
        return math.nan
    return float(np.median(np.subtract.outer(x, y)))


def shift_interval(a: Sequence[float], b: Sequence[float], confidence: float = 0.95,
                   n_boot: int = 4000, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the Hodges-Lehmann shift (each sample resampled on its own).

    Deterministic for a given ``seed``; (nan, nan) when either sample is empty.
    """
    x, y = _finite(a), _finite(b)
    if x.size == 0 or y.size == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    xs = x[rng.integers(0, x.size, size=(n_boot, x.size))]
    ys = y[rng.integers(0, y.size, size=(n_boot, y.size))]
    shifts = np.median(xs[:, :, None] - ys[:, None, :], axis=(1, 2))
    lo, hi = np.percentile(shifts, [50 * (1 - confidence), 50 * (1 + confidence)])
    return (float(lo), float(hi))


def holm(pvalues: Sequence[float]) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (same order as given; NaNs stay NaN and are not counted)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, math.nan)
    idx = np.nonzero(np.isfinite(p))[0]
    m = idx.size
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def weighted_skewness(values: Sequence[float], counts: Sequence[float]) -> float:
    """Sample skewness g1 = m3 / m2^1.5 of ``values`` repeated ``counts`` times; nan if undefined.

    Negative = left-skewed (the longer tail on the side of small values); nan when the total count
    is 0 or every sample has the same value.
    """
    x = np.asarray(values, dtype=float)
    w = np.asarray(counts, dtype=float)
    keep = np.isfinite(x) & np.isfinite(w) & (w > 0)
    x, w = x[keep], w[keep]
    total = float(w.sum())
    if total <= 0:
        return math.nan
    mu = float((w * x).sum() / total)
    m2 = float((w * (x - mu) ** 2).sum() / total)
    m3 = float((w * (x - mu) ** 3).sum() / total)
    return math.nan if m2 <= 1e-15 else m3 / m2 ** 1.5


def total_variation(p: Sequence[float], q: Sequence[float]) -> float:
    """Total variation distance 0.5 * sum |p - q| of two histograms (each normalised to sum 1; in [0, 1]).

    nan when either histogram is empty (sums to 0) or their lengths differ.
    """
    a, b = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    if a.shape != b.shape or not (a.sum() > 0 and b.sum() > 0):
        return math.nan
    return float(0.5 * np.abs(a / a.sum() - b / b.sum()).sum())


def _plateau_rows(minutes: np.ndarray, curves: np.ndarray, fraction: float) -> np.ndarray:
    """:func:`plateau_time` of every row of ``curves`` (rows x checkpoints, ``minutes`` ascending)."""
    ok = np.isfinite(curves)
    n_ok = ok.sum(axis=1)
    last = curves.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1)
    final = curves[np.arange(len(curves)), last]
    with np.errstate(invalid="ignore"):
        hit = ok & (curves >= fraction * final[:, None] - 1e-12)
    out = minutes[np.argmax(hit, axis=1)]
    return np.where((n_ok >= 2) & (final > 0) & hit.any(axis=1), out, np.nan)


def plateau_shift_interval(minutes: Sequence[float], early: np.ndarray, late: np.ndarray,
                           confidence: float = 0.95, fraction: float = 0.95, n_boot: int = 2000,
                           seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of plateau(late) - plateau(early) [min] over runs.

    ``early`` and ``late`` are (runs x checkpoints) matrices of success on the checkpoints
    ``minutes``; each is resampled by run on its own, its median curve (NaNs ignored) is taken
    and :func:`plateau_time` is applied. Resamples whose difference is undefined are dropped;
    (nan, nan) when either matrix has no rows or no resample is defined.
    """
    t = np.asarray(minutes, dtype=float)
    a, b = np.asarray(early, dtype=float), np.asarray(late, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[0] == 0 or b.shape[0] == 0:
        return (math.nan, math.nan)
    order = np.argsort(t, kind="stable")
    t, a, b = t[order], a[:, order], b[:, order]
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN checkpoints of a resample
        ma = np.nanmedian(a[rng.integers(0, a.shape[0], (n_boot, a.shape[0]))], axis=1)
        mb = np.nanmedian(b[rng.integers(0, b.shape[0], (n_boot, b.shape[0]))], axis=1)
    d = _plateau_rows(t, mb, fraction) - _plateau_rows(t, ma, fraction)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return (math.nan, math.nan)
    lo, hi = np.percentile(d, [50 * (1 - confidence), 50 * (1 + confidence)])
    return (float(lo), float(hi))


def proportion_difference_interval(k1: int, n1: int, k2: int, n2: int,
                                   confidence: float = 0.95) -> tuple[float, float]:
    """Newcombe's hybrid score interval (his method 10) of k1/n1 - k2/n2, from the two Wilson intervals.

    (nan, nan) when either group is empty. Unlike the Wald interval it stays inside [-1, 1] and is not
    degenerate at 0/n or n/n, where Table I's cells often sit.
    """
    if n1 <= 0 or n2 <= 0:
        return (math.nan, math.nan)
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson_interval(k1, n1, confidence)
    l2, u2 = wilson_interval(k2, n2, confidence)
    d = p1 - p2
    return (d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2))


def bootstrap_p(draws: Sequence[float]) -> float:
    """Two-sided bootstrap p of "the effect is 0" from bootstrap draws of the effect (NaNs dropped).

    2 x the smaller of the shares of draws at or below 0 and at or above 0, each with the +1 correction
    (so never 0); ties at 0 count on both sides; nan without a finite draw.
    """
    d = _finite(draws)
    if d.size == 0:
        return math.nan
    below = (np.count_nonzero(d <= 0) + 1) / (d.size + 1)
    above = (np.count_nonzero(d >= 0) + 1) / (d.size + 1)
    return float(min(1.0, 2.0 * min(below, above)))


def plateau_difference(minutes: Sequence[float], a: np.ndarray, b: np.ndarray, censor_at: float,
                       fraction: float = 0.95, n_boot: int = 2000,
                       seed: int = 0) -> tuple[float, float, float, float]:
    """Plateau(a) - plateau(b) [min] of the median success curves of two run groups: (estimate, lo, hi, p).

    ``a`` and ``b`` are (runs x checkpoints) success matrices on ``minutes``. A median curve that ends at 0
    has no plateau (:func:`plateau_time`); it is censored at ``censor_at`` (a time after the training's
    end: "not plateaued by the end"). The 95 % interval is the percentile bootstrap over runs (each group
    resampled on its own), p the two-sided bootstrap p (:func:`bootstrap_p`). All nan when a group is empty.
    """
    t = np.asarray(minutes, dtype=float)
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[0] == 0 or y.shape[0] == 0:
        return (math.nan, math.nan, math.nan, math.nan)
    order = np.argsort(t, kind="stable")
    t, x, y = t[order], x[:, order], y[:, order]

    def plateaus(curves: np.ndarray) -> np.ndarray:
        out = _plateau_rows(t, curves, fraction)
        return np.where(np.isfinite(out), out, censor_at)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN checkpoints
        est = float(plateaus(np.nanmedian(x, axis=0)[None, :])[0] - plateaus(np.nanmedian(y, axis=0)[None, :])[0])
        rng = np.random.default_rng(seed)
        mx = np.nanmedian(x[rng.integers(0, x.shape[0], (n_boot, x.shape[0]))], axis=1)
        my = np.nanmedian(y[rng.integers(0, y.shape[0], (n_boot, y.shape[0]))], axis=1)
    d = plateaus(mx) - plateaus(my)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return (est, float(lo), float(hi), bootstrap_p(d))
