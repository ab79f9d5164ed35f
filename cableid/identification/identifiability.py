"""Identifiability of a run: what its information matrix says before the fit is trusted.

For the whitened Jacobian ``J`` at the estimate, the information matrix ``I = J^T J`` gives the
rank and condition of the problem (after scaling every parameter to unit information, so units
do not matter), the standard deviations ``sqrt(diag(I^-1))`` and the correlations. With lengths
only, an anchor can slide along its cable while the offset follows (``|a - p| = e + o`` hardly
changes when the platform moves little), so the anchor-offset correlation is the tell-tale of a
run with too little motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cableid.errors import NotIdentifiableError
from cableid.identification.layout import Layout

if TYPE_CHECKING:
    import pandas as pd

MAX_STD_M = 0.05
"""Anchors and offsets with a standard deviation above this [m] are 'not determined'."""


@dataclass(frozen=True)
class Identifiability:
    """What the run determines.

    Attributes
    ----------
    names : tuple of str
        Parameter names.
    std : ndarray, shape (P,)
        Standard deviations.
    rank : int
        Numerical rank of the scaled information matrix.
    condition : float
        Its condition number (inf when singular).
    anchor_offset_correlation : ndarray, shape (n,)
        Largest absolute correlation between a cable's anchor coordinates and its offset
        (zeros when offsets are not estimated).
    undetermined : tuple of str
        Parameters the run does not determine.
    """

    names: tuple[str, ...]
    std: np.ndarray
    rank: int
    condition: float
    anchor_offset_correlation: np.ndarray
    undetermined: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """True when every parameter is determined."""
        return not self.undetermined

    def summary(self) -> str:
        """One line."""
        s = f"rank {self.rank}/{len(self.names)}, condition {self.condition:.3g}"
        if self.anchor_offset_correlation.size and np.any(self.anchor_offset_correlation):
            s += f", max anchor-offset correlation {np.max(self.anchor_offset_correlation):.3f}"
        if self.undetermined:
            s += ", not determined: " + ", ".join(self.undetermined[:6])
            if len(self.undetermined) > 6:
                s += f" (+{len(self.undetermined) - 6} more)"
        return s

    def to_dict(self) -> dict[str, object]:
        """TOML-friendly summary."""
        return {
            "rank": int(self.rank),
            "parameters": len(self.names),
            "condition": float(self.condition) if np.isfinite(self.condition) else -1.0,
            "max_anchor_offset_correlation": float(np.max(self.anchor_offset_correlation))
            if self.anchor_offset_correlation.size else 0.0,
            "undetermined": list(self.undetermined),
        }

    def to_pandas(self) -> pd.DataFrame:
        """Standard deviation and determined flag per parameter."""
        import pandas as pd

        return pd.DataFrame(
            {"std": self.std, "determined": [n not in self.undetermined for n in self.names]},
            index=pd.Index(self.names, name="parameter"),
        )


def analyse(info: np.ndarray, cov: np.ndarray, layout: Layout, *,
            max_std: float = MAX_STD_M) -> Identifiability:
    """Identifiability from the information matrix ``info`` (P, P) and covariance ``cov``.

    Parameters
    ----------
    info, cov : ndarray, shape (P, P)
    layout : Layout
        The parameters' names, groups and units.
    max_std : float
        Threshold [m] for the parameters in metres (anchors, offsets); the others are 'not
        determined' when their std is not finite (in the null space of ``info``).
    """
    names = layout.names
    P = info.shape[0]
    diag = np.diag(info)
    scale = np.sqrt(np.where(diag > 0, diag, 1.0))
    S = info / np.outer(scale, scale)
    ev, vecs = np.linalg.eigh(S)
    top = max(float(ev[-1]), 1e-300)
    rank = int(np.sum(ev > 1e-12 * top)) - int(np.sum(diag <= 0))
    rank = max(rank, 0)
    condition = float(top / ev[0]) if ev[0] > 1e-12 * top else float("inf")
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    std = np.where(diag > 0, std, np.inf)
    n, d = layout.n, layout.dimension
    corr = np.zeros(n)
    if "anchors" in layout and "offsets" in layout:
        first_a, first_o = layout.slice("anchors").start, layout.slice("offsets").start
        for i in range(n):
            o = first_o + i
            for j in range(d):
                a = first_a + i * d + j
                den = np.sqrt(cov[a, a] * cov[o, o])
                if den > 0:
                    corr[i] = max(corr[i], abs(cov[a, o]) / den)
    geometric = np.zeros(P, dtype=bool)
    geometric[layout.indices("m")] = True
    # parameters in the null space of a singular information matrix are not determined, however
    # small the pseudo-inverse makes their std
    null = np.zeros(P, dtype=bool)
    for k in np.flatnonzero(ev <= 1e-12 * top):
        null |= np.abs(vecs[:, k]) > 0.1
    null |= diag <= 0
    std = np.where(null, np.inf, std)
    bad = [names[k] for k in range(P) if geometric[k] and not std[k] <= max_std]
    bad += [names[k] for k in range(P) if not geometric[k] and not np.isfinite(std[k])]
    return Identifiability(names=names, std=std, rank=rank, condition=condition,
                           anchor_offset_correlation=corr, undetermined=tuple(bad))


def check_motion(pose: np.ndarray, noise: float, *, what: str = "anchors") -> float:
    """Raise if the platform hardly moved; return the motion span [m].

    The span is the largest over axes of the 2nd-98th percentile range of the camera positions.

    Raises
    ------
    NotIdentifiableError
        If the span is below 1 cm or below 20 camera-noise sigmas.
    """
    lo, hi = np.percentile(pose, [2, 98], axis=0)
    span = float(np.max(hi - lo))
    limit = max(0.01, 20 * noise)
    if span < limit:
        raise NotIdentifiableError(
            f"the run has too little motion to identify the {what}: the platform moved "
            f"{span * 1000:.1f} mm, at least {limit * 1000:.0f} mm are needed"
        )
    return span


__all__ = ["MAX_STD_M", "Identifiability", "analyse", "check_motion"]
