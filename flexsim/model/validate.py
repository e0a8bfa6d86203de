"""Validation of the composite beam against Euler-Bernoulli theory (``flexsim model validate``).

A single clamped link is built by the same :func:`flexsim.model.mjcf.add_beam` as the robot and
compared with the analytic cantilever:

* bending frequencies f_n = (beta_n L)^2 / (2 pi L^2) sqrt(E I / (rho A)), with beta_n L from
  1 + cos(x) cosh(x) = 0, and with a tip mass M_t from
  1 + cos x cosh x + mu x (cos x sinh x - sin x cosh x) = 0, mu = M_t / (rho A L);
* static tip deflection under a tip load F: F L^3 / (3 E I); under its own weight w = rho A g:
  w L^4 / (8 E I);
* first torsion frequency of a clamped-free shaft: sqrt(G J / (rho I_p)) / (4 L).

The model side linearises MuJoCo's own model (``mj_fullM`` and the tangent stiffness of
:mod:`flexsim.model.statics`) about the straight beam.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import brentq

from flexsim.model.mjcf import AXIS_Y, add_beam
from flexsim.model.params import RobotParams, Tube
from flexsim.model.statics import eigenfrequencies, mass_matrix, tangent_stiffness

__all__ = [
    "ValidationRow",
    "build_clamped_beam",
    "cantilever_roots",
    "validate_beam",
]

#: tip load of the static check [N], and the tip mass of the frequency check [kg]
TIP_LOAD = 50.0
TIP_MASS = 2.0


@dataclass(frozen=True)
class ValidationRow:
    quantity: str
    N: int
    model: float
    analytic: float

    @property
    def error_pct(self) -> float:
        return 100.0 * (self.model - self.analytic) / self.analytic

    def as_dict(self) -> dict[str, object]:
        return {
            "quantity": self.quantity,
            "N": self.N,
            "model": self.model,
            "analytic": self.analytic,
            "error_pct": self.error_pct,
        }


def cantilever_roots(mu: float, n: int = 2) -> list[float]:
    """First n roots x = beta L of the clamped-free frequency equation with tip-mass ratio mu."""

    def f(x: float) -> float:
        c, s, ch, sh = np.cos(x), np.sin(x), np.cosh(x), np.sinh(x)
        return float(1.0 + c * ch + mu * x * (c * sh - s * ch))

    roots: list[float] = []
    grid = np.linspace(1e-3, 4.0 * np.pi * n, 4000 * n)
    vals = [f(x) for x in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
        if fa * fb < 0:
            roots.append(brentq(f, a, b, xtol=1e-14))
            if len(roots) == n:
                break
    return roots


def build_clamped_beam(
    tube: Tube,
    length: float,
    segments: int,
    *,
    torsion: bool = True,
    tip_mass: float = 0.0,
    gravity: float = 0.0,
) -> mujoco.MjModel:
    """A cantilever along +x, clamped at the origin, optional point mass at the free end."""
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, -gravity]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    last, end, _ = add_beam(
        spec.worldbody, name="beam", length=length, tube=tube, segments=segments, torsion=torsion
    )
    tip = last.add_body(name="tip", pos=[end, 0.0, 0.0])
    tip.add_site(name="tip")
    if tip_mass > 0:
        tip.mass = tip_mass
        tip.ipos = [0.0, 0.0, 0.0]
        tip.inertia = [1e-12] * 3  # a point mass, as the frequency equation assumes
        tip.explicitinertial = True
    return spec.compile()


def _dofs(model: mujoco.MjModel, kind: str) -> np.ndarray:
    return np.array(
        [model.jnt_dofadr[j] for j in range(model.njnt) if kind in model.joint(j).name], dtype=int
    )


def _frequencies(model: mujoco.MjModel, kind: str) -> np.ndarray:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    idx = _dofs(model, kind)
    K = tangent_stiffness(model, d, d.qpos, idx)
    M = mass_matrix(model, d)[np.ix_(idx, idx)]
    return eigenfrequencies(K, M)


def _tip_deflection(model: mujoco.MjModel, force: np.ndarray | None) -> float:
    """Linear static deflection of the tip site: dz = J K^-1 (J^T F + Q_gravity)."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    idx = _dofs(model, "bend_y")
    K = tangent_stiffness(model, d, d.qpos, idx)
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, d, jacp, None, model.site("tip").id)
    load = -np.array(d.qfrc_bias)  # gravity at zero velocity
    if force is not None:
        load = load + jacp.T @ force
    dq = np.linalg.solve(K, load[idx])
    return float((jacp[:, idx] @ dq)[2])


def validate_beam(
    params: RobotParams, segments: tuple[int, ...] = (4, 8, 16)
) -> list[ValidationRow]:
    """Rows comparing the composite beam (link 1's length and tube) with the analytic values."""
    t = params.tube
    L = float(params.link_lengths[0])
    EI = t.youngs_modulus * t.second_moment
    rhoA = t.mass_per_length
    g = params.gravity
    scale = np.sqrt(EI / rhoA) / (2 * np.pi * L**2)
    f_free = [x**2 * scale for x in cantilever_roots(0.0)]
    f_mass = [x**2 * scale for x in cantilever_roots(TIP_MASS / (rhoA * L))]
    f_twist = np.sqrt(t.shear_modulus * t.torsion_constant / (t.density * t.polar_moment)) / (4 * L)
    d_load = TIP_LOAD * L**3 / (3 * EI)
    d_weight = rhoA * g * L**4 / (8 * EI)
    assert AXIS_Y[1] < 0  # in-plane hinges lift for positive angles: a downward load bends down
    rows: list[ValidationRow] = []
    for n in segments:
        free = build_clamped_beam(t, L, n)
        fb = _frequencies(free, "bend_y")
        fm = _frequencies(build_clamped_beam(t, L, n, tip_mass=TIP_MASS), "bend_y")
        ft = _frequencies(free, "twist")
        loaded = -_tip_deflection(free, np.array([0.0, 0.0, -TIP_LOAD]))
        weight = -_tip_deflection(build_clamped_beam(t, L, n, gravity=g), None)
        rows += [
            ValidationRow("f1_bending_hz", n, float(fb[0]), f_free[0]),
            ValidationRow("f2_bending_hz", n, float(fb[1]), f_free[1]),
            ValidationRow("f1_bending_tipmass_hz", n, float(fm[0]), f_mass[0]),
            ValidationRow("f2_bending_tipmass_hz", n, float(fm[1]), f_mass[1]),
            ValidationRow("tip_deflection_load_m", n, loaded, d_load),
            ValidationRow("tip_deflection_weight_m", n, weight, d_weight),
            ValidationRow("f1_torsion_hz", n, float(ft[0]), float(f_twist)),
        ]
    return rows
