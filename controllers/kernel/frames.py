"""The local orbital frame RTN (radial, transverse or along-track, normal), written once.

For a state [r, v]: e_R = r/|r|, e_N = (r x v)/|r x v|, e_T = e_N x e_R. The NumPy functions stack the unit
vectors as *rows* (``rtn_basis``: inertial -> RTN is ``basis @ vec``); the CasADi one as *columns*
(``rtn_matrix``: RTN -> inertial is ``matrix @ vec_rtn``), the form the NMPC and the filter use inside their
symbolic dynamics. Both work on the same definition, so a thrust decided in RTN is the thrust applied.
"""

from __future__ import annotations

from typing import TypeVar

import casadi as ca
import numpy as np

__all__ = ["rtn_basis", "to_rtn", "from_rtn", "rtn_matrix", "rtn_matrices"]

_Symbolic = TypeVar("_Symbolic", ca.SX, ca.MX)


def rtn_basis(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows are the radial, transverse (along-track) and normal unit vectors; works on (3,) or (N, 3)."""
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    e_r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    e_n = h / np.linalg.norm(h, axis=-1, keepdims=True)
    e_t = np.cross(e_n, e_r)
    return np.stack([e_r, e_t, e_n], axis=-2)


def to_rtn(vec: np.ndarray, r_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
    """Components of inertial vector(s) in the RTN frame of the reference state(s)."""
    basis = rtn_basis(r_ref, v_ref)
    return np.einsum("...ij,...j->...i", basis, np.asarray(vec, dtype=float))


def from_rtn(vec_rtn: np.ndarray, r_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
    """Inertial vector(s) from RTN components in the frame of the reference state(s)."""
    basis = rtn_basis(r_ref, v_ref)
    return np.einsum("...ji,...j->...i", basis, np.asarray(vec_rtn, dtype=float))


def rtn_matrices(states: np.ndarray) -> np.ndarray:
    """[e_R e_T e_N] as columns for each row of ``states`` (n, 6): an (n, 3, 3) array (RTN -> inertial)."""
    return np.swapaxes(rtn_basis(states[:, 0:3], states[:, 3:6]), 1, 2)


def rtn_matrix(state: _Symbolic) -> _Symbolic:
    """[e_R e_T e_N] (3 x 3, columns) of a symbolic state [r, v, ...] (RTN -> inertial)."""
    r, v = state[0:3], state[3:6]
    radial = r / ca.norm_2(r)
    h = ca.cross(r, v)
    normal = h / ca.norm_2(h)
    return ca.horzcat(radial, ca.cross(normal, radial), normal)
