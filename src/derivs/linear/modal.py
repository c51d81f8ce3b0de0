"""The real modal form x = M ξ (:class:`ModalDecomposition`), the modal
control matrix and which control moves which mode (:func:`modal_authority`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derivs.linear.model import LinearModel
from derivs.linear.modes import Mode

__all__ = ["ModalDecomposition", "modal_authority", "modal_decomposition"]


@dataclass(frozen=True)
class ModalDecomposition:
    """x = M ξ, ξ̇ = A_nn ξ + B_n c (docs/method.md §10).

    Attributes
    ----------
    M : ndarray, shape (4, 4)
        Real modal matrix.  Column i belongs to mode i (in the order of
        :func:`eigen_modes`): a complex pair (η, η̄) gives the columns
        2 Re η, 2 Im η; a real mode its eigenvector.  For the hoverfly this
        is the paper's M = [2 Re η1, 2 Im η1, η3, η4].
    A_nn : ndarray, shape (4, 4)
        M⁻¹ A M: real block-diagonal, a block [[σ, ω], [−ω, σ]] for each
        pair λ = σ ± iω, the eigenvalue on the diagonal for a real mode.
    B_n : ndarray, shape (4, 4) or None
        M⁻¹ B: row i is the input of every control to modal coordinate ξ_i.
    authority : ndarray, shape (4 modes, 4 controls) or None
        :func:`modal_authority`: how strongly each control moves each mode,
        relative to the strongest control of that mode.
    moves : ndarray of bool, same shape, or None
        ``authority >= settings.authority_threshold``.
    """

    M: np.ndarray
    A_nn: np.ndarray
    B_n: np.ndarray | None
    authority: np.ndarray | None
    moves: np.ndarray | None


def modal_authority(modes: tuple[Mode, ...], B: np.ndarray) -> np.ndarray:
    """Relative modal input |wᵢᴴ bⱼ| / maxⱼ |wᵢᴴ bⱼ| of control j to mode i.

    wᵢ are the left eigenvectors (rows of V⁻¹).  This is the PBH eigenvector
    test made graded: mode i is uncontrollable from control j exactly when
    wᵢᴴ bⱼ = 0.  Dividing by the strongest control of the same mode makes the
    number independent of how the eigenvectors are scaled.  A mode that no
    control moves gets a row of zeros.
    """
    V = np.column_stack([m.eigenvector for m in modes])
    inputs = np.abs(np.linalg.solve(V, B))
    top = inputs.max(axis=1, keepdims=True)
    return np.divide(inputs, top, out=np.zeros_like(inputs), where=top > 0)


def modal_decomposition(
    model: LinearModel, modes: tuple[Mode, ...], threshold: float = 0.05
) -> ModalDecomposition:
    """The real modal form of ``model`` from its ordered ``modes``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When A is defective (the eigenvectors do not span the state space).
    """
    cols = []
    for mode in modes:
        v = mode.eigenvector
        if mode.eigenvalue.imag > 0:
            cols.append(2 * v.real)
        elif mode.eigenvalue.imag < 0:
            cols.append(2 * v.conj().imag)  # the partner stores conj(η): 2 Im η
        else:
            cols.append(v.real)
    M = np.column_stack(cols)
    if np.linalg.cond(M) > 1e12:
        raise np.linalg.LinAlgError("A is defective: the eigenvectors do not span the state space")
    A_nn = np.linalg.solve(M, model.A @ M)
    if model.B is None:
        return ModalDecomposition(M=M, A_nn=A_nn, B_n=None, authority=None, moves=None)
    authority = modal_authority(modes, model.B)
    return ModalDecomposition(
        M=M, A_nn=A_nn, B_n=np.linalg.solve(M, model.B), authority=authority,
        moves=authority >= threshold,
    )
