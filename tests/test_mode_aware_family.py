"""A mode-aware plan's motion over the payload range and the plan between its members
(flexsim.mode_aware_family), and the adaptive run that plans from them."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from flexsim.adaptive import AdaptOptions, PayloadAdapter, replan_mode_aware
from flexsim.controllers.laws import make_controller
from flexsim.mode_aware import end_pose_modes, mode_aware_options
from flexsim.mode_aware_family import ModeAwareFamily, mode_aware_family, rule_options
from flexsim.model.reduced import ReducedModel
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.bounds import dense_check
from flexsim.planners.cases import cached_case_trajectory
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import ReducedPlant
from flexsim.sim.simulation import SimOptions, simulate

N = 40
STEP = 1.0  # kg: six plans, 0 ... 5 kg (the adaptive run's default is 0.5 kg)


@pytest.fixture(scope="module")
def nominal(model: ReducedModel) -> Trajectory:
    opts = mode_aware_options(model, "pctom", PlannerOptions(N=N))
    traj, _ = cached_case_trajectory(model, "pctom_elastic", opts, label="pctom_ma")
    return traj


@pytest.fixture(scope="module")
def family(model: ReducedModel, nominal: Trajectory) -> ModeAwareFamily:
    return mode_aware_family(model, nominal, step=STEP)


def _limits(traj: Trajectory) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in traj.meta["limits"].items()}


@pytest.mark.slow
def test_the_family_holds_the_rules_plans_at_its_payloads(
    model: ReducedModel, nominal: Trajectory, family: ModeAwareFamily
) -> None:
    np.testing.assert_allclose(family.payloads, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    t_e = [p.duration for p in family.plans]
    assert all(b > a for a, b in itertools.pairwise(t_e))
    assert t_e[0] == pytest.approx(nominal.duration, rel=1e-6)
    # each shaped at its own robot's modes, which a payload lowers
    f = [p.meta["shaper"]["requested"]["modes"][0]["frequency_hz"] for p in family.plans]
    assert all(b < a for a, b in itertools.pairwise(f))


@pytest.mark.slow
def test_at_a_member_the_plan_is_that_members(model: ReducedModel, family: ModeAwareFamily) -> None:
    here = model.with_payload(2.0)
    got = family.plan_for(here)
    assert got.trajectory.meta["family"] == {"payloads": [2.0, 2.0], "weight": 0.0}
    assert got.stretch == pytest.approx(1.0, abs=5e-4)
    member = family.plans[2]
    n = min(len(member.t), len(got.trajectory.t))
    np.testing.assert_allclose(got.trajectory.q_A[:n], member.q_A[:n], atol=2e-3)
    # the member's own shaper, off the modes by its grid's rounding (and the stretch)
    own = member.meta["shaper"]["frequency_error"]
    assert got.trajectory.meta["shaper"]["frequency_error"] == pytest.approx(own, abs=6e-4)


@pytest.mark.slow
@pytest.mark.parametrize("mass", [1.4, 3.7])
def test_between_members_every_bound_holds_near_the_solved_plan(
    model: ReducedModel, nominal: Trajectory, family: ModeAwareFamily, mass: float
) -> None:
    """Between two members: a motion of the line at rest at both ends, every bound of the
    rule on the model with that payload (its d2Q_A bound and corner included) held on the
    control-cycle samples no worse than on the two plans, the modes interpolated as computed,
    and near the plan solved in full for that payload (1 kg spacing, N = 40 here; at the
    default 0.5 kg, N = 200 within 0.6 %, docs/adaptive.md)."""
    here = model.with_payload(mass)
    got = family.plan_for(here)
    traj = got.trajectory
    assert traj.meta["family"]["payloads"] == [np.floor(mass), np.ceil(mass)]
    np.testing.assert_allclose(traj.q_A[[0, -1]], nominal.q_A[[0, -1]], atol=1e-9)
    assert np.abs(traj.z[1:4][:, [0, -1]]).max() < 1e-9  # at rest: speed, acceleration, jerk
    _, opts, _ = rule_options(here, nominal)
    assert set(got.bounds) == {"Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A", "ddQ_A", "M_corner"}
    excess = dense_check(here, traj.z, got.bounds, _limits(traj))
    i, j, _ = family.neighbours(mass)
    own = [family.plans[k].meta["violations_pct"] for k in (i, j)]
    assert all(v <= max(0.0, *(p[n] for p in own)) + 1e-3 for n, v in excess.items()), excess
    # the d2Q_A bound is the rule's at the identified model's first mode
    ddQ = _limits(traj)["ddQ_A"]
    f_computed = min(m.frequency_hz for m in end_pose_modes(here.with_path(*nominal.chain.line)))
    f_between = min(f for f, _ in family.modes_for(mass))
    assert f_between == pytest.approx(f_computed, rel=0.01)
    f_rule = min(f for _, f, _ in opts.shaper.modes)  # type: ignore[union-attr]
    np.testing.assert_allclose(ddQ * f_rule, np.asarray(opts.limits["ddQ_A"]) * f_between)
    solved = replan_mode_aware(here, nominal)
    assert solved.duration * (1 - 1e-3) <= traj.duration <= solved.duration * 1.03
    assert traj.meta["shaper"]["frequency_error"] < 0.05  # within the rule's band


@pytest.mark.slow
def test_the_adaptive_run_plans_from_the_family(
    model: ReducedModel, nominal: Trajectory, family: ModeAwareFamily
) -> None:
    """On the reduced plant with 2.4 kg on board: identified, planned from the family within the
    modelled latency, the record names the two plans; without a family (family_step None) the
    plan is solved in full."""
    law = make_controller("ac", model)
    plant = ReducedPlant(model.with_payload(2.4))
    opts = SimOptions(settle=0.6, hold=0.2)
    run = simulate(plant, law, nominal, opts, adapter=PayloadAdapter(law, nominal, family=family))
    rec = run.meta["adaptation"]
    assert not rec["fell_back"] and not rec["held"], rec
    assert "mode-aware plan family" in rec["replan"]
    assert rec["family_payloads_kg"] == [2.0, 3.0]
    assert rec["payload_identified_kg"] == pytest.approx(2.4, abs=0.05)
    assert run.duration == pytest.approx(nominal.duration * rec["stretch"])
    full = PayloadAdapter(law, nominal, AdaptOptions(family_step=None))
    assert full.family is None
    run2 = simulate(plant, law, nominal, opts, adapter=full)
    rec2 = run2.meta["adaptation"]
    assert rec2["replan"].startswith("planned again by its mode-aware rule (flexsim.mode_aware")
    assert run2.duration == pytest.approx(rec2["t_e_replanned"])
    assert run2.duration * (1 - 1e-3) <= run.duration <= run2.duration * 1.03


def test_what_the_family_cannot_plan_is_refused(model: ReducedModel, nominal: Trajectory) -> None:
    with pytest.raises(ValueError, match="payload step"):
        mode_aware_family(model, nominal, step=0.0)
    bare = {k: v for k, v in nominal.meta.items() if k != "origin"}
    with pytest.raises(ValueError, match="mode-aware rule"):
        mode_aware_family(model, Trajectory(**nominal.arrays(), meta=bare, chain=nominal.chain))
    with pytest.raises(ValueError, match="keep its chain"):
        mode_aware_family(model, Trajectory(**nominal.arrays(), meta=nominal.meta))
    with pytest.raises(ValueError, match="increasing payloads"):
        ModeAwareFamily(np.array([1.0, 0.0]), (nominal, nominal))
    # a PTPTOM plan whose joint angles are not the IK the family plans between (2 pi apart)
    arrays = nominal.arrays()
    arrays["q_A"] = arrays["q_A"] + np.array([2 * np.pi, 0.0, 0.0])
    turned = Trajectory(**arrays, meta={**nominal.meta, "kind": "ptptom"}, chain=nominal.chain)
    with pytest.raises(ValueError, match="another IK branch"):
        mode_aware_family(model, turned)
