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


ROTATION_ADVICE_DEG = 10.0
"""The rotation suggested to a run that leaves attachments undetermined [deg, +-]."""


def weak_directions(info: np.ndarray, layout: Layout, *, count: int = 2,
                    terms: int = 3) -> list[str]:
    """The ``count`` weakest directions of the (unit-scaled) information matrix, each as its
    ``terms`` largest loadings (``+0.71 c1.anchor_x -0.71 c1.attachment_x``)."""
    diag = np.diag(info)
    scale = np.sqrt(np.where(diag > 0, diag, 1.0))
    ev, vecs = np.linalg.eigh(info / np.outer(scale, scale))
    out = []
    for k in range(min(count, ev.size)):
        v = vecs[:, k]
        top = np.argsort(-np.abs(v))[:terms]
        out.append(" ".join(f"{v[j]:+.2f} {layout.names[j]}" for j in top))
    return out


ROTATION_MIN_DEG = 1.0
"""A rotation range below this [deg] (or below 20 orientation-noise sigmas) does not excite
the attachments: what the fit would take from it is the camera's orientation noise."""


def unexcited_attachments(layout: Layout, span_deg: np.ndarray | None,
                          noise_rad: float = 0.0) -> list[str]:
    """Attachment parameters the run's rotation does not excite.

    Component ``j`` of an attachment moves the cable only under a rotation about another axis
    (planar: the yaw); with no rotation about such an axis beyond :data:`ROTATION_MIN_DEG` (or
    20 noise sigmas) it is confounded with the anchor and the offset — however small the std
    the orientation noise would make it look.
    """
    if "attachments" not in layout:
        return []
    limit = max(ROTATION_MIN_DEG, 20.0 * np.degrees(noise_rad))
    span = np.zeros(1 if layout.dimension == 2 else 3) if span_deg is None else span_deg
    moved = np.asarray(span) >= limit
    names = [n for n in layout.names if ".attachment_" in n]
    if moved.size == 1:
        return [] if moved[0] else names
    return [n for n in names if not any(moved[k] for k in range(3) if "xyz"[k] != n[-1])]


def rotation_advice(ident: Identifiability, info: np.ndarray, layout: Layout,
                    span_deg: np.ndarray | None, noise_rad: float = 0.0,
                    held: frozenset[str] = frozenset()) -> str | None:
    """Why a rigid platform's attachments are not determined and what motion would fix it, or
    None when the run determines them.

    Attachments are confounded with anchors and offsets unless the platform rotates: a
    rotation about axis k moves every attachment component but the k-th, so component ``j``
    needs a rotation about another axis (a planar platform: any yaw).

    Parameters
    ----------
    ident : Identifiability
    info : ndarray, shape (P, P)
    layout : Layout
    span_deg : ndarray, shape (k,), or None
        The run's rotation range about each world axis (``k = 1``: yaw) [deg].
    noise_rad : float
        The camera's orientation noise [rad] (:func:`unexcited_attachments`).
    held : set of str
        Parameters a prior of the nominal file determines (not blamed on the motion).
    """
    unexcited = set(unexcited_attachments(layout, span_deg, noise_rad)) - set(held)
    bad = [n for n in layout.names
           if ".attachment_" in n and (n in ident.undetermined or n in unexcited)]
    if not bad or "attachments" not in layout:
        return None
    shown = ", ".join(bad[:4]) + (f" (+{len(bad) - 4} more)" if len(bad) > 4 else "")
    axes = "xyz"
    if span_deg is None or len(span_deg) == 1:
        turned = "" if span_deg is None else f"the platform turned by only {span_deg[0]:.1f} deg"
        fix = f"rotate the platform by +-{ROTATION_ADVICE_DEG:.0f} deg about the plane's normal"
    else:
        turned = "the platform turned by only " + ", ".join(
            f"{s:.1f}" for s in span_deg) + " deg about x, y, z (2nd-98th percentile)"
        need = sorted({k for n in bad for k in range(3) if axes[k] != n[-1]})
        small = [k for k in need if span_deg[k] < ROTATION_ADVICE_DEG] or need
        fix = (f"rotate the platform by +-{ROTATION_ADVICE_DEG:.0f} deg about "
               + " and ".join(axes[k] for k in small))
    weak = weak_directions(info, layout)
    return (f"the run does not determine {shown}: attachments are confounded with the anchors "
            f"and offsets unless the platform rotates; {turned + '; ' if turned else ''}{fix} "
            f"(weakest directions: {'; '.join(weak)})")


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


__all__ = ["MAX_STD_M", "ROTATION_ADVICE_DEG", "ROTATION_MIN_DEG", "Identifiability", "analyse",
           "check_motion", "rotation_advice", "unexcited_attachments", "weak_directions"]
