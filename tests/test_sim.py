"""Closed loop: the simulator on both plants, PD vs AC, the estimator on the real robot."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexsim.analysis.rerun_log import write_rrd
from flexsim.controllers.laws import ControlLaw, make_controller
from flexsim.infra.errors import InputError
from flexsim.model.mjcf import (
    MjcfOptions,
    SimulationUnstableError,
    build_robot,
    single_factorization_model,
)
from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.path import Path as FlexPath
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.polynomial import polynomial_trajectory
from flexsim.sim.handover import Adaptation, AdaptationRecord
from flexsim.sim.plants import MjcfPlant, ReducedPlant
from flexsim.sim.runlog import RunLog, RunLogFileError
from flexsim.sim.simulation import SensorNoise, SimOptions, simulate


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


@pytest.fixture(scope="module")
def fig6(model: ReducedModel, line: FlexPath) -> Trajectory:
    return polynomial_trajectory(model, line, 1.05)


@pytest.fixture(scope="module")
def lumped(params: RobotParams) -> ReducedModel:
    """The paper's reduced model: one lumped K, no beam deflection (eq. 14 as written)."""
    return build_reduced_model(with_overrides(params, {"reduced.beam_compliance": False}))


@pytest.fixture(scope="module")
def robot(params: RobotParams):  # type: ignore[no-untyped-def]
    return build_robot(params, MjcfOptions(timestep=4e-4))


@pytest.fixture(scope="module")
def mjcf_runs(robot, model: ReducedModel, fig6: Trajectory) -> dict[str, RunLog]:  # type: ignore[no-untyped-def]
    opts = SimOptions(hold=0.6)
    return {
        c: simulate(MjcfPlant(robot), make_controller(c, model), fig6, opts) for c in ("pd", "ac")
    }


def test_ac_on_the_reduced_model_is_almost_exact(lumped: ReducedModel, line: FlexPath) -> None:
    """Zero noise, no delay, the paper's lumped model: the feed-forward is exact there;
    measured max error 1.9e-4 m/s^2 (ZOH of the drive command and RK4), q_A within 1.2e-6 rad."""
    run = simulate(
        ReducedPlant(lumped),
        make_controller("ac", lumped),
        polynomial_trajectory(lumped, line, 1.05),
        SimOptions(sensor_delay=0.0, hold=0.3),
    )
    e = run["a2"] - run["a2_des"]
    assert np.max(np.abs(e)) < 0.01
    assert np.max(np.abs(run["q_A"] - run["q_A_des"])) < 1e-5
    assert run.meta["sensor_delay_cycles"] == 0


def test_feedforward_is_exact_on_the_beam_model(model: ReducedModel, fig6: Trajectory) -> None:
    """With the beams' out-of-plane deflection (eq. 15') the feed-forward alone (every gain
    0) drives the reduced plant along z: measured q_A within 4.1e-7 rad, a2 within 1e-5 m/s^2;
    the closed loop's torque loop sees the elbow offset the plant's rigid sensor lacks
    (measured 0.18 m/s^2 peak)."""
    assert model.beam_compliance
    law = make_controller("ac", model)
    zero = dataclasses.replace(
        law.gains, K_PM=np.zeros(3), K_DM=np.zeros(3), K_PQ=np.zeros(3), K_DQ=np.zeros(3)
    )
    opts = SimOptions(sensor_delay=0.0, hold=0.3)
    ff = simulate(ReducedPlant(model), make_controller("ac", model, gains=zero), fig6, opts)
    assert np.max(np.abs(ff["q_A"] - ff["q_A_des"])) < 1e-6
    assert np.max(np.abs(ff["a2"] - ff["a2_des"])) < 1e-4
    ac = simulate(ReducedPlant(model), law, fig6, opts)
    assert np.max(np.abs(ac["a2"] - ac["a2_des"])) < 0.3


def test_eq18_torque_reference_is_what_costs_accuracy(lumped: ReducedModel, line: FlexPath) -> None:
    """The paper's literal Q_A,d of eq. (18) against the eq.-(20) estimate: the estimator's
    lumped-mass error becomes a disturbance (measured: 0.19 vs 0.003 m/s^2 peak)."""
    opts = SimOptions(sensor_delay=0.0, hold=0.3)
    fig6 = polynomial_trajectory(lumped, line, 1.05)
    lit = simulate(
        ReducedPlant(lumped), make_controller("ac", lumped, torque_reference="eq18"), fig6, opts
    )
    con = simulate(ReducedPlant(lumped), make_controller("ac", lumped), fig6, opts)
    err = [np.max(np.abs(r["a2"] - r["a2_des"])) for r in (lit, con)]
    assert err[0] > 10 * err[1]


def test_ac_beats_pd_on_the_real_robot(mjcf_runs: dict[str, RunLog]) -> None:
    """Fig. 6: measured RMS error 5.06 (PD) vs 0.36 (AC) m/s^2, residual vibration 0.86 vs
    0.015 m/s^2 (hold 1 s; here 0.6 s)."""
    err, resid = {}, {}
    for c, r in mjcf_runs.items():
        e = r["a2"] - r["a2_des"]
        err[c], resid[c] = _rms(e[r.phase("motion")]), _rms(e[r.phase("hold")])
    assert err["pd"] > 5 * err["ac"]
    assert resid["pd"] > 5 * resid["ac"]
    assert err["ac"] < 1.0  # m/s^2, against a peak of 18


def test_estimator_tracks_the_true_gear_torque(mjcf_runs: dict[str, RunLog]) -> None:
    """Eq. (20) on the MJCF robot: measured RMS error 0.9 / 2.1 / 1.5 N m (AC run)."""
    r = mjcf_runs["ac"]
    sel = ~r.phase("settle")
    err = np.sqrt(np.mean((r["Q_A_est"] - r["Q_A_true"])[sel] ** 2, axis=0))
    scale = np.sqrt(np.mean(r["Q_A_true"][sel] ** 2, axis=0))
    assert np.all(err < 4.0)
    assert np.all(err < 0.1 * scale)  # measured 2.4 / 2.1 / 7.2 %


def test_run_starts_in_static_equilibrium(mjcf_runs: dict[str, RunLog]) -> None:
    """The springs start pre-loaded by gravity: nothing moves in the settle phase."""
    r = mjcf_runs["ac"]
    settle = r.phase("settle")
    assert np.max(np.abs(r["a2"][settle] - r["a2"][0])) < 0.02
    # the torque loop trims the start by 12 um (MJCF vs reduced-model statics), measured
    assert np.max(np.abs(r["tcp"][settle] - r["tcp"][0])) < 1e-4
    # and the start is the sagged pose, not the undeformed one: the gear carries gravity
    assert np.all(np.abs(r["Q_A_true"][0, 1:]) > 10.0)


def test_sensor_delay_and_noise(model: ReducedModel, fig6: Trajectory) -> None:
    law = make_controller("ac", model)
    noisy = SimOptions(hold=0.2, sensor_delay=1.6e-3, noise=SensorNoise(acc=0.05, seed=3))
    a = simulate(ReducedPlant(model), law, fig6, noisy)
    b = simulate(ReducedPlant(model), law, fig6, noisy)
    c = simulate(
        ReducedPlant(model),
        law,
        fig6,
        dataclasses.replace(noisy, noise=SensorNoise(acc=0.05, seed=4)),
    )
    assert a.meta["sensor_delay_cycles"] == 4
    np.testing.assert_array_equal(a["u_motor"], b["u_motor"])  # seeded: reproducible
    assert np.max(np.abs(a["u_motor"] - c["u_motor"])) > 0
    assert _rms((a["a2"] - a["a2_des"])[a.phase("motion")]) < 0.2  # still tracks


def test_unstable_run_names_time_and_joint(
    params: RobotParams, model: ReducedModel, fig6: Trajectory
) -> None:
    rk4 = build_robot(params, MjcfOptions(timestep=4e-4, integrator="rk4"))
    with pytest.raises(
        SimulationUnstableError,
        match=r"between t = [\d.]+ s and [\d.]+ s .* "
        r"in joint '\w+'",
    ):
        simulate(MjcfPlant(rk4), make_controller("pd", model), fig6, SimOptions(hold=0.0))


@pytest.mark.parametrize(
    ("controller", "options"),
    [
        ("ac", {}),
        ("ac", {"sensor_delay": 0.0}),
        ("pd", {"noise": SensorNoise(acc=0.05, q_M=1e-5, seed=3), "record_qpos": False}),
    ],
)
def test_compiled_loop_equals_the_python_loop(
    robot, model: ReducedModel, fig6: Trajectory, controller: str, options: dict
) -> None:  # type: ignore[no-untyped-def]
    """flexsim.sim.fastloop runs the same operations in the same order: bit-identical logs."""
    law = make_controller(controller, model)
    opts = [SimOptions(hold=0.2, settle=0.05, compiled_loop=c, **options) for c in (True, False)]
    runs = [simulate(MjcfPlant(robot), law, fig6, o) for o in opts]
    assert [r.meta["compiled_loop"] for r in runs] == [True, False]  # really two loops
    for k in runs[0].fields:
        np.testing.assert_array_equal(runs[0][k], runs[1][k], err_msg=k)
    if runs[0].qpos is not None:
        np.testing.assert_array_equal(runs[0].qpos, runs[1].qpos)
    assert np.max(np.abs(runs[0]["u_motor"])) > 0.1  # the controller really acted


@dataclasses.dataclass(frozen=True)
class _StiffenedGains:
    """A test adapter: after 20 ms of the settle phase the same trajectory with the motor
    gains doubled, blended in over 10 ms (the rows :mod:`flexsim.sim.handover` gives the loop)."""

    law: ControlLaw
    trajectory: Trajectory
    window: float = 0.02
    budget: float = 0.1
    latency: float = 0.004
    max_stretch: float = 1.0
    blend: float = 0.01

    def __call__(self, q_M, dq_M, u_motor, cycle: float) -> Adaptation:  # type: ignore[no-untyped-def]
        g = self.law.gains
        stiff = dataclasses.replace(g, K_PM=2.0 * g.K_PM, K_DM=2.0 * g.K_DM)
        law = dataclasses.replace(self.law, gains=stiff)
        return Adaptation(law, self.trajectory, AdaptationRecord(n_samples=len(q_M)))


def test_the_hand_over_runs_as_rows_in_both_loops(
    robot, model: ReducedModel, fig6: Trajectory
) -> None:  # type: ignore[no-untyped-def]
    """An adaptation's new references and gain schedule are rows the loop reads: the C loop
    runs the blend as the Python loop does, bit for bit, and the new gains act (the run is not
    the nominal one)."""
    law = make_controller("ac", model)
    adapter = _StiffenedGains(law, fig6)
    opts = [SimOptions(hold=0.1, settle=0.06, compiled_loop=c) for c in (True, False)]
    runs = [simulate(MjcfPlant(robot), law, fig6, o, adapter=adapter) for o in opts]
    assert [r.meta["compiled_loop"] for r in runs] == [True, False]
    for k in runs[0].fields:
        np.testing.assert_array_equal(runs[0][k], runs[1][k], err_msg=k)
    rec = AdaptationRecord.of(runs[0])
    assert rec is not None and rec.as_dict() == runs[0].meta["adaptation"]
    assert rec.fell_back is False and rec.n_samples == round(0.02 / 4e-4) - 1
    assert rec.blend_s == pytest.approx(0.01) and rec.t_e_adapted == fig6.duration
    assert rec.payload_identified_kg is None and "payload_identified_kg" not in rec.as_dict()
    nominal = simulate(MjcfPlant(robot), law, fig6, opts[0])
    assert AdaptationRecord.of(nominal) is None
    u, u0 = runs[0]["u_motor"], nominal["u_motor"]
    switch = round((0.02 + 0.004) / 4e-4)
    np.testing.assert_array_equal(u[:switch], u0[:switch])  # the same run up to the switch
    assert np.max(np.abs(u[switch:] - u0[switch:])) > 1e-3


def test_an_adaptation_record_names_a_key_it_does_not_know() -> None:
    rec = AdaptationRecord(payload_identified_kg=2.0, fell_back=False)
    assert AdaptationRecord.from_dict(rec.as_dict()) == rec
    with pytest.raises(
        InputError, match=r"unknown field.*payload_kg.*valid:.*payload_identified_kg"
    ):
        AdaptationRecord.from_dict({"payload_kg": 2.0})


def test_single_factorization_step_equals_implicitfast(robot) -> None:  # type: ignore[no-untyped-def]
    """The plant's model (h D folded into the armature, Euler without its implicit damping)
    takes MuJoCo's implicitfast step: the same trajectory to rounding from a start with every
    mode excited; the accelerometers read the integrated (implicit) qacc instead of M^-1 f,
    measured 2.5e-4 of the peak here (0.001 % normalised RMS in the closed loop)."""
    fast = MjcfPlant(robot).model
    assert fast is not robot.model
    assert fast.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(
        fast.dof_armature - robot.model.dof_armature, fast.opt.timestep * robot.model.dof_damping
    )
    datas = [mujoco.MjData(m) for m in (robot.model, fast)]
    acc = []
    for m, d in zip((robot.model, fast), datas, strict=True):
        d.qvel[:] = 0.3 * np.sin(np.arange(m.nv))  # every mode excited
        d.ctrl[:] = [2.0, -3.0, 1.0]
        mujoco.mj_step(m, d, 500)
        acc.append(np.array(d.sensordata[6:12]))
    a, b = datas
    assert np.max(np.abs(a.qpos - b.qpos)) < 1e-9
    assert np.max(np.abs(a.qvel - b.qvel)) < 1e-7
    assert np.max(np.abs(acc[0] - acc[1])) < 5e-4 * np.max(np.abs(acc[0]))
    # the robot's own model stays physical (mass matrix, energies)
    assert robot.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_single_factorization_only_where_it_is_the_same_step(params: RobotParams) -> None:
    rk4 = build_robot(params, MjcfOptions(timestep=4e-4, integrator="rk4")).model
    assert single_factorization_model(rk4) is rk4
    m = build_robot(params, MjcfOptions(timestep=4e-4)).model
    m.actuator_biastype[0] = int(mujoco.mjtBias.mjBIAS_AFFINE)  # a velocity-dependent drive
    assert single_factorization_model(m) is m


def test_trajectory_interpolation_is_exact_for_polynomials() -> None:
    """Between samples: every derivative exact for a quintic, the value for degree 9."""
    t = np.linspace(0.0, 1.0, 11)
    amp = np.array([0.3, -0.5, 0.8])
    tq = np.linspace(-0.1, 1.1, 301)
    tc = np.clip(tq, 0, 1)
    quintic = np.polynomial.polynomial.Polynomial([0, 0, 0, 10, -15, 6])  # rest-to-rest
    nonic = np.polynomial.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
    for coef, orders in ((quintic, range(5)), (nonic, range(1))):
        z = np.stack([coef.deriv(k)(t)[:, None] * amp for k in range(5)])
        zero = np.zeros_like(z[0])
        traj = Trajectory(t, *z, zero, zero, zero, zero, zero, zero)
        got = traj.flat_output_at(tq)
        for k in orders:
            ref = coef.deriv(k)(tc)[:, None] * amp
            if k:
                ref[(tq < 0) | (tq > 1)] = 0.0
            np.testing.assert_allclose(got[k], ref, atol=1e-9 * 10**k)
    moving = Trajectory(t[:6], *z[:, :6], *(np.zeros((6, 3)),) * 6)
    with pytest.raises(ValueError, match="must be at rest at its end"):
        moving.flat_output_at(tq)


def test_run_log_roundtrip_and_rrd(
    tmp_path: Path, mjcf_runs: dict[str, RunLog], robot, model: ReducedModel
) -> None:  # type: ignore[no-untyped-def]
    r = mjcf_runs["ac"]
    out = r.save(tmp_path / "run.npz")
    back = RunLog.load(out)
    np.testing.assert_array_equal(back["a2"], r["a2"])
    assert back.qpos is not None and back.meta["controller"]["controller"] == "ac"
    assert back["bending_moment"].shape == (len(r.t), 16)
    np.savez(tmp_path / "bad.npz", t=r.t)
    with pytest.raises(RunLogFileError, match="missing key"):
        RunLog.load(tmp_path / "bad.npz")
    rrd = write_rrd(tmp_path / "run.rrd", {"mjcf": (r, robot)}, kinematics=model.kinematics)
    assert rrd.stat().st_size > 10_000
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if Path(exe).exists():
        res = subprocess.run(
            [exe, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120
        )
        assert res.returncode == 0, res.stderr
    assert not list(tmp_path.glob(".*.tmp"))  # atomic: no temp file left behind


def test_compiled_loop_rejects_a_function_that_is_not_a_controller_step() -> None:
    import casadi as ca

    from flexsim.sim.fastloop import _build_library

    x = ca.SX.sym("x", 3)
    with pytest.raises(ValueError, match=r"not a controller step.*inputs \[3\]"):
        _build_library(ca.Function("f", [x], [x]))
