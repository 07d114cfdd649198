"""Power of the pre-registered one-sided tests (``docs/preregistration.md``, "Power").

Every function gives the probability that a one-sided test at level ``alpha`` rejects when the true
effect is ``difference`` *in the tested direction* (a positive number is an effect the test looks for).

* Welch's t-test: the noncentral t (``scipy.stats.nct``) with the Welch-Satterthwaite degrees of
  freedom of the two arms' standard deviations and sizes, noncentrality ``difference / se``.
* The one-sample t-test: the noncentral t with ``n - 1`` degrees of freedom.
* Fisher's exact test: exact, by enumerating the two binomial failure counts and summing the
  probability of the tables the test rejects. Its power saws up and down with n (the test is
  discrete), so ``seeds_needed`` finds an n where it crosses the target, not always the smallest; the
  enumeration grows as n^2, so its search stops at ``FISHER_SEEDS_CAP``.

``smallest_detectable`` and ``seeds_needed`` invert these: the smallest effect a given n detects, and
the smallest n (equal per arm) that detects a given effect.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize
import scipy.stats
from numpy.typing import ArrayLike

SEEDS_CAP = 10_000
FISHER_SEEDS_CAP = 1_000


def _t_power(noncentrality: np.ndarray, df: np.ndarray, alpha: float) -> np.ndarray:
    critical = scipy.stats.t.ppf(1.0 - alpha, df)
    return scipy.stats.nct.sf(critical, df, noncentrality)


def welch_power(
    difference: ArrayLike, sd_x: float, sd_y: float, n_x: ArrayLike, n_y: ArrayLike, alpha: float
) -> np.ndarray:
    """Power of the one-sided Welch t-test.

    :param difference: true ``mean(x) - mean(y)``, signed so that positive is the tested direction.
    :param sd_x: standard deviation of arm x.
    :param sd_y: standard deviation of arm y.
    :param n_x: runs in arm x (at least 2).
    :param n_y: runs in arm y (at least 2).
    :param alpha: one-sided level.
    """
    d, nx, ny = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (difference, n_x, n_y)))
    if sd_x == 0 and sd_y == 0:  # no spread: the test rejects exactly when the difference is positive
        return (d > 0).astype(float)
    vx, vy = sd_x**2 / nx, sd_y**2 / ny
    df = (vx + vy) ** 2 / (vx**2 / (nx - 1) + vy**2 / (ny - 1))
    return _t_power(d / np.sqrt(vx + vy), df, alpha)


def one_sample_power(difference: ArrayLike, sd: float, n: ArrayLike, alpha: float) -> np.ndarray:
    """Power of the one-sided one-sample t-test.

    :param difference: true distance of the mean from the tested value, positive in the tested direction.
    :param sd: standard deviation of the sample.
    :param n: runs (at least 2).
    :param alpha: one-sided level.
    """
    d, size = np.broadcast_arrays(np.asarray(difference, dtype=float), np.asarray(n, dtype=float))
    if sd == 0:
        return (d > 0).astype(float)
    return _t_power(d * np.sqrt(size) / sd, size - 1, alpha)


def fisher_power(rate_x: float, rate_y: float, n_x: int, n_y: int, alpha: float) -> float:
    """Exact power of Fisher's one-sided test that arm x fails less often than arm y (``alternative="less"``
    on the table ``[[failed_x, n_x - failed_x], [failed_y, n_y - failed_y]]``); swap the arms for ``greater``.

    :param rate_x: true failure rate of arm x.
    :param rate_y: true failure rate of arm y.
    :param n_x: runs in arm x.
    :param n_y: runs in arm y.
    :param alpha: one-sided level.
    """
    failed_x = np.arange(n_x + 1)[:, np.newaxis]
    failed_y = np.arange(n_y + 1)[np.newaxis, :]
    # Given the total failures, the test rejects when at most `critical` of them fall in arm x: the
    # largest count whose one-sided p, P(at most that many in arm x | margins), is at most alpha.
    total = np.arange(n_x + n_y + 1)
    first_above = scipy.stats.hypergeom.ppf(alpha, n_x + n_y, total, n_x)
    at_or_below = scipy.stats.hypergeom.cdf(first_above, n_x + n_y, total, n_x) <= alpha
    critical = np.where(at_or_below, first_above, first_above - 1)
    rejected = failed_x <= critical[failed_x + failed_y]
    weight = scipy.stats.binom.pmf(failed_x, n_x, rate_x) * scipy.stats.binom.pmf(failed_y, n_y, rate_y)
    return float(weight[rejected].sum())


def smallest_detectable(power_at: Callable[[float], float], power: float, upper: float) -> float:
    """The smallest effect in ``[0, upper]`` that reaches ``power``; nan when even ``upper`` does not.

    :param power_at: power as a function of the effect, increasing.
    :param power: target power (0.8).
    :param upper: the largest effect considered.
    """
    if power_at(upper) < power:
        return float("nan")
    if power_at(0.0) >= power:
        return 0.0
    return float(scipy.optimize.brentq(lambda effect: power_at(effect) - power, 0.0, upper, xtol=1e-10 * max(upper, 1)))


def seeds_needed(power_at_n: Callable[[int], float], power: float, cap: int = SEEDS_CAP) -> int | None:
    """The smallest n (per arm, from 2 up to ``cap``) whose power reaches ``power``; None beyond the cap.

    Found by bisection, since the power of the t-tests grows with n for an effect on the tested side (and
    never reaches a target above ``alpha`` for an effect on the other side); Fisher's saws around that
    growth, so for it the n found is one where the power crosses the target.

    :param power_at_n: power as a function of the size.
    :param power: target power (0.8).
    :param cap: the largest n searched.
    """
    if power_at_n(cap) < power:
        return None
    low, high = 1, cap  # power_at_n(high) reaches the target; low is below every size that does
    while high - low > 1:
        middle = (low + high) // 2
        if power_at_n(middle) >= power:
            high = middle
        else:
            low = middle
    return high
