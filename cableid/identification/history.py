"""Estimates over time (:class:`History`): the growing-window re-fits of the offline fit, the
recursive estimators' own history."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class History:
    """Estimates over time.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times [s] (relative to the run's ``t0_ns``).
    theta : ndarray, shape (K, P)
        Estimate using the data up to ``t``.
    std : ndarray, shape (K, P)
        Its standard deviation (NaN when the estimator gives none).
    names : tuple of str
    units : tuple of str
        Unit of each parameter (empty: not known).
    """

    t: np.ndarray
    theta: np.ndarray
    std: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...] = ()

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``<name>`` and ``<name>_std`` indexed by ``t``."""
        import pandas as pd

        data: dict[str, np.ndarray] = {}
        for k, n in enumerate(self.names):
            data[n] = self.theta[:, k]
            data[f"{n}_std"] = self.std[:, k]
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))


__all__ = ["History"]
