"""Payload identification, re-timing and the adaptive run."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.adaptive import AdaptOptions, PayloadAdapter
from flexsim.analysis.metrics import residual_vibration
from flexsim.controllers.laws import make_controller
from flexsim.controllers.payload import (
    IdentificationError,
    identify_payload,
    modulating_kernels,
    theta_terms,
)
from flexsim.model.mjcf import MjcfOptions, build_robot
from flexsim.model.params import RobotParams, with_overrides
from flexsim.model.reduced import ReducedModel, build_reduced_model
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.cases import cached_case_trajectory
from flexsim.planners.problem import InfeasibleProblemError, PlannerOptions
from flexsim.planners.rescale import retime
from flexsim.sim.loop_interface import SAMPLE
from flexsim.sim.plants import MjcfPlant, ReducedPlant
from flexsim.sim.runlog import RunLog
from flexsim.sim.simulation import SensorNoise, SimOptions, simulate

T = 4e-4


@pytest.fixture(scope="module")
def plan(model: ReducedModel) -> Trajectory:
    traj, _ = cached_case_trajectory(model, "pctom_elastic", PlannerOptions(N=50))
    return traj


def _settle_data(run: RunLog, opts: SimOptions, k: int = 250) -> tuple[np.ndarray, ...]:
    """What the controller had after k cycles (d = 1): samples with the noise it saw."""
    noise = opts.noise.draw(len(run.t)) if opts.noise.any else np.zeros((len(run.t), SAMPLE.size))
    sl = SAMPLE.slices
    got = k - 1
    q_M = run["q_M"][:got] + noise[1 : got + 1, sl["q_M"]]
    dq_M = run["dq_M"][:got] + noise[1 : got + 1, sl["dq_M"]]
    return q_M, dq_M, run["u_motor"][:got]


def test_modulating_kernels_derivatives_match_finite_differences() -> None:
    w, w1, w2, w3, wm, w2m = modulating_kernels(400, 1e-5)  # fine grid for the differences
    for f, df in ((w, w1), (w1, w2), (w2, w3)):
        fd = np.gradient(f, 1e-5)
        assert np.max(np.abs(fd[2:-2] - df[2:-2])) < 1e-3 * np.max(np.abs(df))
    for f in (w, w1, w2, w3):  # no boundary terms in the integration by parts
        assert abs(f[0]) < 1e-9 * np.max(np.abs(f)) and abs(f[-1]) < 1e-9 * np.max(np.abs(f))
    assert len(wm) == len(w2m) == len(w) - 1


def test_theta_terms_split_the_payload_exactly(model: ReducedModel) -> None:
    q = np.array([[0.1, -0.4, 1.1], [0.0, -0.2, 0.9]])
    f = model.parametric["Q_G"]
    f0, fm, fw = theta_terms(f, q)
    for row in range(2):
        at = np.asarray(f(q[row], [2.5, 0.0])).ravel()
        np.testing.assert_allclose(f0[row] + 2.5 * fm[row], at, rtol=1e-12, atol=1e-9)
        h = 1e-6  # the moment term against a finite difference in c at m = 1
        fd = (np.asarray(f(q[row], [1.0, h])) - np.asarray(f(q[row], [1.0, -h]))).ravel() / (2 * h)
        np.testing.assert_allclose(fw[row], fd, rtol=1e-6, atol=1e-7)


def test_with_payload_shares_compiled_code_and_matches_a_fresh_build(
    model: ReducedModel, params: RobotParams
) -> None:
    heavy = model.with_payload(3.0, 0.05)
    assert heavy.flat_compiled is model.flat_compiled  # nothing built or compiled again
    fresh = build_reduced_model(
        with_overrides(params, {"payload.mass": 3.0, "payload.com_offset": 0.05})
    )
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (5, 20, 3))
    a, b = heavy.flat_outputs(z), fresh.flat_outputs(z)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-10, atol=1e-9)
    assert not np.allclose(a["Q_A"], model.flat_outputs(z)["Q_A"])


@pytest.mark.parametrize(("mass", "offset"), [(0.0, 0.0), (3.0, 0.0), (3.0, 0.05), (5.0, 0.0)])
def test_identification_on_the_reduced_plant_finds_the_known_payload(
    model: ReducedModel, plan: Trajectory, mass: float, offset: float
) -> None:
    opts = SimOptions(settle=0.3, hold=0.0)
    run = simulate(
        ReducedPlant(model.with_payload(mass, offset)), make_controller("ac", model), plan, opts
    )
    est = identify_payload(model, *_settle_data(run, opts), T)
    assert abs(est.mass - mass) < 0.02, est
    assert est.mass_sigma < 0.05
    if mass > 0:
        assert est.com_offset_identified and abs(est.com_offset - offset) < 0.005, est


def test_identification_on_the_mjcf_robot_with_noise(
    params: RobotParams, model: ReducedModel, plan: Trajectory
) -> None:
    opts = SimOptions(settle=0.3, hold=0.0, noise=SensorNoise(acc=0.05, seed=3))
    robot = build_robot(params, MjcfOptions(timestep=4e-4, payload=3.0))
    run = simulate(MjcfPlant(robot, record_qpos=False), make_controller("ac", model), plan, opts)
    est = identify_payload(model, *_settle_data(run, opts), T)
    assert abs(est.mass - 3.0) <= 0.15, est


def test_identification_refuses_short_or_saturated_data(model: ReducedModel) -> None:
    z = np.zeros((40, 3))
    with pytest.raises(IdentificationError, match="need at least"):
        identify_payload(model, z, z, z, T)
    lim = np.asarray(model.params.limits.Q_M_motor)
    u = np.tile(lim, (400, 1))
    with pytest.raises(IdentificationError, match="torque limit"):
        identify_payload(model, np.zeros((400, 3)), np.zeros((400, 3)), u, T)


def test_retime_meets_the_plans_bounds_for_a_heavier_payload(
    model: ReducedModel, plan: Trajectory
) -> None:
    same = retime(model, plan)
    assert abs(same.stretch - 1.0) < 1e-4
    heavy = retime(model.with_payload(3.0), plan)
    assert (
        heavy.stretch > 1.2 and heavy.worst_pct <= max(plan.meta["violations_pct"].values()) + 0.01
    )
    assert heavy.trajectory.duration == pytest.approx(plan.duration * heavy.stretch, rel=1e-9)
    heavy.trajectory.check_chain(model.kinematics)  # the re-timed chain gives its samples
    tight = retime(model.with_payload(3.0), plan, elastic_margin=0.05)
    limit = np.asarray(plan.meta["limits"]["Q_A"])
    own = max(0.0, *plan.meta["violations_pct"].values()) / 100  # the plan's worst own excess
    assert tight.stretch > heavy.stretch
    assert np.all(np.abs(tight.trajectory.Q_A).max(axis=0) <= 0.95 * limit * (1 + own + 2e-5))
    weak = {**plan.meta["limits"], "Q_M_motor": [0.5, 0.5, 0.5]}  # drives that cannot hold it
    with pytest.raises(InfeasibleProblemError, match="beyond the drives"):
        retime(
            model.with_payload(3.0), Trajectory(**plan.arrays(), meta={**plan.meta, "limits": weak})
        )
    with pytest.raises(ValueError, match="shaped"):
        retime(model, Trajectory(**plan.arrays(), meta={**plan.meta, "shaper": {"kind": "zvd"}}))


def test_the_run_does_not_depend_on_the_compute_time(model: ReducedModel, plan: Trajectory) -> None:
    """The new references take effect at the modelled latency whatever the wall time: a budget
    no machine meets changes nothing of the run, and a latency below the compute time is
    recorded as late, the adapted plan still run."""
    law = make_controller("ac", model)
    opts = SimOptions(settle=0.6, hold=0.2)
    plant = model.with_payload(2.0)
    base = simulate(ReducedPlant(plant), law, plan, opts, adapter=PayloadAdapter(law, plan))
    tight = AdaptOptions(budget=1e-6, latency=0.25)
    same = simulate(ReducedPlant(plant), law, plan, opts, adapter=PayloadAdapter(law, plan, tight))
    np.testing.assert_array_equal(same["q_M"], base["q_M"])
    late = simulate(
        ReducedPlant(plant),
        law,
        plan,
        opts,
        adapter=PayloadAdapter(law, plan, AdaptOptions(latency=1e-3)),
    )
    rec = late.meta["adaptation"]
    assert not rec["fell_back"] and rec["late_s"] > 0 and rec["latency_s"] == 1e-3
    with pytest.raises(ValueError, match="latency must be"):
        AdaptOptions(latency=0.0)


def test_a_failed_identification_runs_the_nominal_plan(
    model: ReducedModel, plan: Trajectory, monkeypatch: pytest.MonkeyPatch
) -> None:
    import flexsim.adaptive as adaptive

    def fail(*a: object, **k: object) -> None:
        raise IdentificationError("the drive of axis [2] is at its torque limit")

    monkeypatch.setattr(adaptive, "identify_payload", fail)
    law = make_controller("ac", model)
    opts = SimOptions(settle=0.6, hold=0.2)
    nominal = simulate(ReducedPlant(model.with_payload(2.0)), law, plan, opts)
    run = simulate(
        ReducedPlant(model.with_payload(2.0)), law, plan, opts, adapter=PayloadAdapter(law, plan)
    )
    rec = run.meta["adaptation"]
    assert rec["fell_back"] and "torque limit" in rec["reason"]
    np.testing.assert_array_equal(run["q_M"], nominal["q_M"])  # exactly the nominal run


@pytest.mark.parametrize("why", ["beyond the rating", "no feasible plan"])
def test_a_payload_with_no_safe_plan_holds_the_start(
    model: ReducedModel, plan: Trajectory, monkeypatch: pytest.MonkeyPatch, why: str
) -> None:
    """A payload identified but with no plan safe for it never starts the nominal plan: the
    arm is held at the start, the controller re-armed for the payload, and the record says
    so (a 2 kg payload read as 9 kg, or one no plan of the family or re-timing can carry)."""
    import dataclasses

    import flexsim.adaptive as adaptive
    from flexsim.planners.family import PlanFamily

    if why == "beyond the rating":
        real = adaptive.identify_payload

        def heavy(*a: object, **k: object) -> object:
            return dataclasses.replace(real(*a, **k), mass=9.0)  # type: ignore[arg-type]

        monkeypatch.setattr(adaptive, "identify_payload", heavy)
    else:

        def infeasible(*a: object, **k: object) -> None:
            raise InfeasibleProblemError("no re-timing meets the bounds (a test)")

        monkeypatch.setattr(adaptive, "retime", infeasible)
        monkeypatch.setattr(PlanFamily, "plan_for", infeasible)
    law = make_controller("ac", model)
    opts = SimOptions(settle=0.6, hold=0.2)
    run = simulate(
        ReducedPlant(model.with_payload(2.0)), law, plan, opts, adapter=PayloadAdapter(law, plan)
    )
    rec = run.meta["adaptation"]
    assert rec["held"] and not rec["fell_back"], rec
    assert ("rated" if why == "beyond the rating" else "a test") in rec["reason"]
    moving = ~run.phase("settle")
    # the desired motion is the start itself, and the arm stays there
    des = run["tcp_des"][moving]
    np.testing.assert_allclose(des, np.broadcast_to(des[:1], des.shape), atol=1e-12)
    # the line it did not run is 2.1 m long: the arm stays within centimetres of the start
    # (re-armed for the rated 5 kg while carrying 2 it settles a few cm off), and re-armed
    # for the payload it carries it comes back onto the start to within a millimetre
    err = np.linalg.norm(run["tcp"][moving] - des, axis=1)
    assert err.max() < 0.05
    if why == "no feasible plan":
        assert err[-1] < 1e-3
    assert run.duration == pytest.approx(plan.duration)


def test_adaptive_run_removes_most_of_a_3kg_payloads_vibration(
    params: RobotParams, model: ReducedModel, plan: Trajectory
) -> None:
    law = make_controller("ac", model)
    opts = SimOptions(settle=0.6, hold=1.0, noise=SensorNoise(acc=0.05), record_qpos=False)
    robot = build_robot(params, MjcfOptions(timestep=4e-4, payload=3.0))
    nominal = simulate(MjcfPlant(robot, record_qpos=False), law, plan, opts)
    adaptive = simulate(
        MjcfPlant(robot, record_qpos=False), law, plan, opts, adapter=PayloadAdapter(law, plan)
    )
    rec = adaptive.meta["adaptation"]
    assert not rec["fell_back"], rec
    assert abs(rec["payload_identified_kg"] - 3.0) <= 0.15
    assert rec["t_e_adapted"] > rec["t_e_nominal"] == plan.duration
    assert adaptive.duration == rec["t_e_adapted"]
    assert residual_vibration(nominal) >= 3.0 * residual_vibration(adaptive)
    assert rec["elastic_margin"] == pytest.approx(0.03 * rec["payload_identified_kg"])


def test_the_nominal_payload_keeps_the_plan(model: ReducedModel, plan: Trajectory) -> None:
    law = make_controller("ac", model)
    run = simulate(
        ReducedPlant(model),
        law,
        plan,
        SimOptions(settle=0.6, hold=0.0),
        adapter=PayloadAdapter(law, plan),
    )
    rec = run.meta["adaptation"]
    assert rec["elastic_margin"] < 1e-3 and abs(rec["t_e_adapted"] / plan.duration - 1) < 1e-3


def test_adaptation_needs_room_in_the_settle_phase(model: ReducedModel, plan: Trajectory) -> None:
    law = make_controller("ac", model)
    with pytest.raises(ValueError, match="settle phase longer"):
        simulate(
            ReducedPlant(model),
            law,
            plan,
            SimOptions(settle=0.5, hold=0.0),
            adapter=PayloadAdapter(law, plan),
        )


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["pctom", "ptptom"])
def test_a_mode_aware_plan_is_planned_again_for_the_identified_payload(
    params: RobotParams, model: ReducedModel, kind: str
) -> None:
    """A mode-aware plan is not re-timed (its shaper would be detuned) but planned again by
    its rule on the identified model: the shaper at that model's end-pose modes (a 2 kg
    payload lowers them), every bound of the plan on the identified model's dense samples."""
    from flexsim.adaptive import replan_mode_aware
    from flexsim.mode_aware import mode_aware_options
    from flexsim.planners.bounds import dense_check

    opts = mode_aware_options(model, kind, PlannerOptions(N=40))
    nominal, _ = cached_case_trajectory(model, f"{kind}_elastic", opts, label=f"{kind}_ma")
    heavy = model.with_payload(2.0)
    again = replan_mode_aware(heavy, nominal)
    f_nom = nominal.meta["shaper"]["modes"][0]["frequency_hz"]
    f_new = again.meta["shaper"]["modes"][0]["frequency_hz"]
    assert f_new < 0.97 * f_nom
    rule = {k: nominal.meta["origin"]["mode_aware"][k] for k in ("band", "ramp_periods", "N")}
    assert {k: again.meta["origin"]["mode_aware"][k] for k in rule} == rule
    limits = {k: np.asarray(v) for k, v in again.meta["limits"].items()}
    worst = dense_check(heavy, again.z, tuple(limits), limits)
    assert max(worst.values()) < 0.5  # % over a bound, on the dense samples
    law = make_controller("ac", model)
    robot = build_robot(params, MjcfOptions(timestep=4e-4, payload=2.0))
    solved = PayloadAdapter(law, nominal, AdaptOptions(family_step=None))  # in full
    run = simulate(
        MjcfPlant(robot, record_qpos=False),
        law,
        nominal,
        SimOptions(settle=0.6, hold=0.6, record_qpos=False),
        adapter=solved,
    )
    rec = run.meta["adaptation"]
    assert not rec["fell_back"] and rec["replan"].startswith("planned again")
    assert run.duration == pytest.approx(rec["t_e_replanned"])
    bare = {k: v for k, v in nominal.meta.items() if k != "origin"}
    with pytest.raises(ValueError, match="mode-aware rule"):
        PayloadAdapter(law, Trajectory(**nominal.arrays(), meta=bare, chain=nominal.chain))
