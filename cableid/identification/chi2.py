"""The two chi-square quantiles the robust fits use, from ``scipy.special``.

``scipy.stats`` would give them too, but importing it costs most of a second, on every CLI
call, also on the ones that stop at a bad input; the regularised incomplete gamma function is
what ``scipy.stats.chi2`` evaluates underneath.
"""

from __future__ import annotations


def chi2_isf(q: float, k: float) -> float:
    """The chi-square value with ``k`` degrees of freedom exceeded with probability ``q``."""
    from scipy import special  # on use: importing it costs a CLI call 0.2 s

    return float(2.0 * special.gammainccinv(0.5 * k, q))


def chi2_median(k: float) -> float:
    """The median of the chi-square distribution with ``k`` degrees of freedom."""
    return chi2_isf(0.5, k)


__all__ = ["chi2_isf", "chi2_median"]
