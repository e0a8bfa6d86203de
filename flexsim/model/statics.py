"""Statics and linearisation of an MJCF model: equilibria, tangent stiffness, eigenfrequencies.

The static residual at zero velocity is r(q) = qfrc_passive(q) - qfrc_bias(q) + J(q)^T f_ext:
spring torques, gravity and external point forces. Equilibria solve r = 0 over a subset of the
dofs (the others held, e.g. locked motors) by Newton's method; the tangent stiffness is
-dr/dq by central differences (exact up to O(h^2); it includes gravity's geometric stiffness).
All joints are hinges here, so qpos and qvel share indices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from flexsim.infra.errors import FlexsimError, InputError

__all__ = [
    "EquilibriumError",
    "eigenfrequencies",
    "mass_matrix",
    "solve_equilibrium",
    "static_residual",
    "tangent_stiffness",
]

FloatArray = NDArray[np.float64]
#: body name -> world-frame force [N] applied at that body's origin
Forces = Mapping[str, ArrayLike]


class EquilibriumError(FlexsimError, RuntimeError):
    """Newton's method did not find a static equilibrium."""


def _check_hinges(model: mujoco.MjModel) -> None:
    if model.nq != model.nv:
        raise InputError(
            f"statics assumes hinge/slide joints only (nq = nv), got nq = "
            f"{model.nq}, nv = {model.nv}"
        )


def static_residual(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: ArrayLike,
    forces: Forces | None = None,
    qfrc: FloatArray | None = None,
) -> FloatArray:
    """r(q) = spring torques - gravity torques + J^T f + qfrc at zero velocity, (nv,).

    ``forces`` follow the bodies (J evaluated at q); ``qfrc`` is a fixed generalised load."""
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    r = np.array(data.qfrc_passive) - np.array(data.qfrc_bias)
    if forces:
        ext = np.zeros(model.nv)
        for body, f in forces.items():
            b = model.body(body).id
            mujoco.mj_applyFT(
                model, data, np.asarray(f, dtype=float), np.zeros(3), data.xpos[b], b, ext
            )
        r += ext
    if qfrc is not None:
        r += qfrc
    return np.asarray(r, dtype=float)


def tangent_stiffness(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: ArrayLike,
    dofs: Sequence[int] | NDArray[np.int_],
    forces: Forces | None = None,
    h: float = 1e-7,
) -> FloatArray:
    """-d r / d q over ``dofs`` (rows and columns), central differences (a fixed ``qfrc``
    does not change it)."""
    q0 = np.array(qpos, dtype=float)
    idx = np.asarray(dofs, dtype=int)
    K = np.zeros((len(idx), len(idx)))
    for c, j in enumerate(idx):
        qp, qm = q0.copy(), q0.copy()
        qp[j] += h
        qm[j] -= h
        K[:, c] = -(
            static_residual(model, data, qp, forces)[idx]
            - static_residual(model, data, qm, forces)[idx]
        ) / (2 * h)
    static_residual(model, data, q0, forces)  # leave data at q0
    return K


def solve_equilibrium(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos0: ArrayLike,
    free_dofs: Sequence[int] | NDArray[np.int_],
    forces: Forces | None = None,
    *,
    qfrc: FloatArray | None = None,
    tol: float = 1e-9,
    max_iter: int = 30,
) -> FloatArray:
    """qpos with r(q)[free] = 0, the other dofs held at ``qpos0``; ``data`` is left there.

    Raises:
        EquilibriumError: no convergence within ``max_iter`` Newton steps (residual reported).
    """
    _check_hinges(model)
    q = np.array(qpos0, dtype=float)
    idx = np.asarray(free_dofs, dtype=int)
    for _ in range(max_iter):
        r = static_residual(model, data, q, forces, qfrc)[idx]
        if np.max(np.abs(r)) < tol:
            return q
        K = tangent_stiffness(model, data, q, idx, forces)
        q[idx] += np.linalg.solve(K, r)
    r = static_residual(model, data, q, forces, qfrc)[idx]
    if np.max(np.abs(r)) < tol:
        return q
    raise EquilibriumError(
        f"no static equilibrium after {max_iter} Newton steps: residual "
        f"{np.max(np.abs(r)):.3g} N m (tolerance {tol:g})"
    )


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> FloatArray:
    """Dense joint-space inertia at the current state (``mj_fullM``), (nv, nv)."""
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M


def eigenfrequencies(K: ArrayLike, M: ArrayLike, n: int | None = None) -> FloatArray:
    """Undamped natural frequencies [Hz] of M x'' + K x = 0, ascending (K symmetrised)."""
    Ka = np.asarray(K, dtype=float)
    w2 = scipy.linalg.eigh(0.5 * (Ka + Ka.T), np.asarray(M, dtype=float), eigvals_only=True)
    f = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    return np.asarray(f[:n] if n is not None else f, dtype=float)
