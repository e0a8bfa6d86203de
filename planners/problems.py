"""The two time-optimal problems as chains (what their constraint rows are built from).

* PCTOM (eq. 29): the chain (28) of the path coordinate sigma (d = 1), q_A(sigma) and its time
  derivatives by the IK and the chain rule of eq. (24)
  (:attr:`flexsim.motion.path.Path.joint_chain`), and dsigma >= 0;
* PTPTOM (eq. 31): the chain (30) of the link angles q_A themselves (d = 3), rest to rest.

The compiled constraint rows of a grid point (:mod:`flexsim.planners.points`) are built from
these maps, so this module (not the planners around it) is part of their cache key.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from flexsim.infra.errors import InputError
from flexsim.motion.path import Path
from flexsim.planners.problem import POLY_SCALE, TimeOptimalProblem, polynomial_guess

__all__ = ["pctom_problem", "ptptom_problem"]


def pctom_problem(path: Path) -> TimeOptimalProblem:
    """The PCTOM chain (d = 1) along ``path``. A path of a family (a line) puts its numeric
    values (the end points) in the problem's ``param``, so every member shares the compiled
    rows; another path is compiled into them."""
    if path.family is not None and path.family_values is not None:
        family_chain = path.joint_chain_family
        param = np.asarray(path.family_values, dtype=float).copy()
        key = _family_key(path)

        def z_of(x: list[ca.SX], p: ca.SX) -> list[ca.SX]:
            return list(family_chain(*x, p))
    else:
        chain = path.joint_chain
        param, key = np.zeros(0), _path_key(path)

        def z_of(x: list[ca.SX], p: ca.SX) -> list[ca.SX]:
            return list(chain(*x))

    def z_numeric(x: np.ndarray) -> np.ndarray:
        return path.joint_derivatives(x[:, :, 0])

    def extra(s: list[ca.SX]) -> tuple[ca.SX, np.ndarray, np.ndarray]:
        # dsigma >= 0 (29), at mid-points too; the normalised s_1 has the sign of dsigma
        return s[1] / POLY_SCALE[1], np.zeros(1), np.full(1, np.inf)

    start = np.zeros((4, 1))
    end = np.zeros((4, 1))
    end[0, 0] = 1.0
    return TimeOptimalProblem(
        kind="pctom",
        d=1,
        z_of=z_of,
        z_numeric=z_numeric,
        x_start=start,
        x_end=end,
        scale=POLY_SCALE[:, None].copy(),
        guess=polynomial_guess(np.zeros(1), np.ones(1)),
        extra=extra,
        key=key,
        param=param,
    )


def _kinematics_key(path: Path) -> str:
    k = path.kinematics
    return f"{k.shoulder.tolist()}|{k.l1}|{k.l2}|{k.elbow_up}"


def _path_key(path: Path) -> str:
    """Hash of what the PCTOM rows depend on beyond the model: r(sigma) and the elbow branch."""
    blob = f"{path.r.serialize()}|{_kinematics_key(path)}"
    return hashlib.sha256(blob.encode()).hexdigest()


def _family_key(path: Path) -> str:
    """Hash of the path's family (not of its member) and the elbow branch."""
    assert path.family is not None
    blob = f"family|{path.family.serialize()}|{_kinematics_key(path)}"
    return hashlib.sha256(blob.encode()).hexdigest()


def ptptom_problem(q_start: ArrayLike, q_end: ArrayLike) -> TimeOptimalProblem:
    """The PTPTOM chain (d = 3) between two link-angle vectors (rest at both ends). The rows
    do not depend on the end points (they enter the NLP's linear boundary rows only), so every
    motion shares the compiled rows."""
    q0 = np.asarray(q_start, dtype=float)
    q1 = np.asarray(q_end, dtype=float)
    if q0.shape != (3,) or q1.shape != (3,):
        raise InputError(f"end points must be 3 link angles, got {q0.tolist()}, {q1.tolist()}")
    if np.max(np.abs(q1 - q0)) < 1e-9:
        raise InputError(f"end points are equal: q_A = {q0.tolist()} rad; nothing to plan")
    start = np.zeros((4, 3))
    end = np.zeros((4, 3))
    start[0], end[0] = q0, q1
    move = np.maximum(np.abs(q1 - q0), 0.05)  # an axis that barely moves still gets a scale
    scale = POLY_SCALE[:, None] * move[None, :]
    scale[0] = np.maximum(np.maximum(np.abs(q0), np.abs(q1)), move)

    def z_of(x: list[ca.SX], p: ca.SX) -> list[ca.SX]:
        return list(x)

    def z_numeric(x: np.ndarray) -> np.ndarray:
        return x

    return TimeOptimalProblem(
        kind="ptptom",
        d=3,
        z_of=z_of,
        z_numeric=z_numeric,
        x_start=start,
        x_end=end,
        scale=scale,
        guess=polynomial_guess(q0, q1 - q0),
        jerk_is_state=True,
        key="joint chain",  # z = the chain itself: nothing beyond the model
    )
