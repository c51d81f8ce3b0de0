"""Controllability of every non-empty subset of the controls
(:class:`Controllability`): Kalman rank, per-mode PBH test and modal
authority.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from derivs.linear.modal import modal_authority
from derivs.linear.model import LinearModel
from derivs.problem import CONTROLS, STATES
from derivs.linear.modes import Mode

__all__ = ["Controllability", "controllability"]


@dataclass(frozen=True)
class Controllability:
    """Controllability of every non-empty subset of the controls.

    Attributes
    ----------
    subsets : tuple of tuple of str
        The 15 subsets, by size, then in :data:`CONTROLS` order.
    kalman_rank : ndarray of int
        Numerical rank of [B_S, Â B_S, Â² B_S, Â³ B_S] with Â = A/ρ(A) (the
        scaling keeps the blocks of comparable size; the rank is that of the
        unscaled matrix), counting singular values above ``rank_rtol`` times
        the largest.
    kalman_sigma_ratio : ndarray
        Smallest over largest singular value of that matrix: how far from
        uncontrollable.
    pbh_margin : ndarray, shape (15, 4 modes)
        σ_min / σ_max of [A − λᵢ I, B_S] (strict PBH rank test per mode).
    authority : ndarray, shape (15, 4 modes)
        The strongest :func:`modal_authority` of the subset's controls on
        each mode.
    rank_rtol, authority_threshold : float
        The tolerances used.
    """

    subsets: tuple[tuple[str, ...], ...]
    kalman_rank: np.ndarray
    kalman_sigma_ratio: np.ndarray
    pbh_margin: np.ndarray
    authority: np.ndarray
    rank_rtol: float
    authority_threshold: float

    @property
    def kalman_controllable(self) -> np.ndarray:
        """Full Kalman rank (the strict mathematical test), per subset."""
        return self.kalman_rank == len(STATES)

    @property
    def mode_controllable(self) -> np.ndarray:
        """Per subset and mode: the PBH rank test passes and some control of
        the subset moves the mode (authority ≥ threshold)."""
        return (self.pbh_margin > self.rank_rtol) & (self.authority >= self.authority_threshold)

    @property
    def controllable(self) -> np.ndarray:
        """Per subset: Kalman rank full and every mode effectively controllable."""
        return self.kalman_controllable & self.mode_controllable.all(axis=1)

    @property
    def controllable_subsets(self) -> list[tuple[str, ...]]:
        """The subsets that make the flight controllable (:attr:`controllable`)."""
        return [s for s, ok in zip(self.subsets, self.controllable) if ok]

    @property
    def kalman_controllable_subsets(self) -> list[tuple[str, ...]]:
        """The subsets with full Kalman rank, however weak some mode's input."""
        return [s for s, ok in zip(self.subsets, self.kalman_controllable) if ok]


def _subsets() -> tuple[tuple[str, ...], ...]:
    return tuple(
        s for k in range(1, len(CONTROLS) + 1) for s in itertools.combinations(CONTROLS, k)
    )


def controllability(
    model: LinearModel,
    modes: tuple[Mode, ...],
    rank_rtol: float = 1e-8,
    authority_threshold: float = 0.05,
) -> Controllability:
    """Kalman rank and per-mode PBH tests for all 15 control subsets."""
    A, B = model.A, model.B
    if B is None:
        raise ValueError("controllability needs control derivatives (B)")
    n = len(STATES)
    rho = max(np.max(np.abs(np.linalg.eigvals(A))), np.finfo(float).tiny)
    A_hat = A / rho
    authority = modal_authority(modes, B)
    subsets = _subsets()
    ranks, ratios, margins, auth = [], [], [], []
    for s in subsets:
        Bs = B[:, [CONTROLS.index(c) for c in s]]
        blocks = [Bs]
        for _ in range(n - 1):
            blocks.append(A_hat @ blocks[-1])
        sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
        ranks.append(int(np.sum(sv > rank_rtol * sv[0])) if sv[0] > 0 else 0)
        ratios.append(sv[n - 1] / sv[0] if sv[0] > 0 else 0.0)
        row = []
        for mode in modes:
            svm = np.linalg.svd(
                np.hstack([A - mode.eigenvalue * np.eye(n), Bs]), compute_uv=False
            )
            row.append(svm[n - 1] / svm[0])
        margins.append(row)
        auth.append(authority[:, [CONTROLS.index(c) for c in s]].max(axis=1))
    return Controllability(
        subsets=subsets,
        kalman_rank=np.array(ranks, dtype=int),
        kalman_sigma_ratio=np.array(ratios),
        pbh_margin=np.array(margins),
        authority=np.array(auth),
        rank_rtol=rank_rtol,
        authority_threshold=authority_threshold,
    )
