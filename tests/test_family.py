"""A motion's plans over the payload range and the plan between them (flexsim.planners.family),
and the adaptive run that plans from them."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from flexsim.adaptive import AdaptOptions, PayloadAdapter
from flexsim.controllers.laws import make_controller
from flexsim.model.reduced import ReducedModel
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.bounds import dense_check
from flexsim.planners.cases import cached_case_trajectory
from flexsim.planners.family import PlanFamily, check_family_motion, motion_family
from flexsim.planners.problem import PlannerOptions
from flexsim.sim.plants import ReducedPlant
from flexsim.sim.simulation import SimOptions, simulate

N = 50


def _plan(model: ReducedModel, case: str, payload: float = 0.0) -> Trajectory:
    traj, _ = cached_case_trajectory(model.with_payload(payload), case, PlannerOptions(N=N))
    return traj


@pytest.fixture(scope="module")
def family(model: ReducedModel) -> PlanFamily:
    return motion_family(model, _plan(model, "pctom_elastic"), step=1.0)


def _limits(traj: Trajectory) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in traj.meta["limits"].items()}


def test_the_family_spans_the_rated_payload_with_one_plan_each(
    model: ReducedModel, family: PlanFamily
) -> None:
    np.testing.assert_allclose(family.payloads, [0, 1, 2, 3, 4, 5])
    t_e = [p.duration for p in family.plans]
    assert all(b > a for a, b in itertools.pairwise(t_e))  # heavier is slower
    # each is the motion's plan at its payload: the nominal one at 0 kg
    assert t_e[0] == pytest.approx(_plan(model, "pctom_elastic").duration, rel=1e-6)


def test_at_a_member_the_plan_is_that_members(model: ReducedModel, family: PlanFamily) -> None:
    """The member's chain, its timing free only by the plan's own worst excess (the re-timing
    may use on one bound what the plan has on another: here < 0.05 % of t_e)."""
    got = family.plan_for(model.with_payload(2.0))
    assert got.trajectory.meta["family"] == {"payloads": [2.0, 2.0], "weight": 0.0}
    np.testing.assert_allclose(
        got.trajectory.chain.spline.u / got.stretch**-4, family.plans[2].chain.spline.u, rtol=1e-12
    )
    assert got.stretch == pytest.approx(1.0, abs=5e-4)


@pytest.mark.parametrize("mass", [0.4, 2.5, 4.7])
def test_between_members_the_plan_keeps_every_bound_near_the_optimum(
    model: ReducedModel, family: PlanFamily, mass: float
) -> None:
    """Between two members: a chain of the motion (at rest at both ends, on the line), every
    bound held on the model with that payload on dense samples, and within 3 % of the plan
    solved with the payload known at 1 kg spacing (0.5 % at the default 0.5 kg, N = 200,
    docs/adaptive.md)."""
    here = model.with_payload(mass)
    got = family.plan_for(here)
    traj = got.trajectory
    traj.check_chain(model.kinematics)
    known = _plan(model, "pctom_elastic", mass)
    np.testing.assert_allclose(traj.q_A[[0, -1]], known.q_A[[0, -1]], atol=1e-9)
    assert np.abs(traj.z[1:4][:, [0, -1]]).max() < 1e-9  # at rest: speed, acceleration, jerk
    excess = dense_check(here, traj.z, tuple(got.bounds), _limits(traj))
    own = family.own_excess_pct(mass)
    # the re-timed plan's samples fall between those the re-timing searched: a peak there may
    # come out higher by a few hundredths of a percent (N = 50)
    assert all(v <= own[n] + 0.05 for n, v in excess.items()), (excess, own)
    assert known.duration * (1 - 1e-4) <= traj.duration <= known.duration * 1.03
    i, j, a = family.neighbours(mass)
    assert family.payloads[i] < mass < family.payloads[j] and 0 < a < 1


def test_the_elastic_margin_tightens_the_elastic_bounds(
    model: ReducedModel, family: PlanFamily
) -> None:
    here = model.with_payload(2.5)
    loose, tight = family.plan_for(here), family.plan_for(here, elastic_margin=0.05)
    assert tight.trajectory.duration > loose.trajectory.duration
    lim = np.asarray(tight.limits["Q_A"])
    np.testing.assert_allclose(lim, 0.95 * _limits(loose.trajectory)["Q_A"])
    own = family.own_excess_pct(2.5)["Q_A"]  # the plans' own, and the samples' shift (above)
    assert np.abs(tight.trajectory.Q_A).max() <= lim.max() * (1 + (own + 0.05) / 100)


def test_beyond_the_family_the_last_plan_is_re_timed(
    model: ReducedModel, family: PlanFamily
) -> None:
    assert family.neighbours(-1.0) == (0, 0, 0.0)
    assert family.neighbours(9.0) == (5, 5, 0.0)


def test_what_a_family_cannot_plan_is_refused(model: ReducedModel) -> None:
    plan = _plan(model, "ptptom_elastic")
    with pytest.raises(ValueError, match="step must be"):
        motion_family(model, plan, step=0.0)
    other = Trajectory(
        **plan.arrays(), meta={**plan.meta, "shaper": {"kind": "zvd"}}, chain=plan.chain
    )
    with pytest.raises(ValueError, match="shaped"):
        check_family_motion(model, other)
    bare = Trajectory(**plan.arrays(), meta=plan.meta)
    with pytest.raises(ValueError, match="no chain"):
        check_family_motion(model, bare)
    with pytest.raises(ValueError, match="family_step"):
        AdaptOptions(family_step=-1.0)
    with pytest.raises(ValueError, match="increasing payloads"):
        PlanFamily(np.array([1.0, 0.0]), (plan, plan))


def test_the_adaptive_run_plans_from_the_family(model: ReducedModel, family: PlanFamily) -> None:
    """A 1.7 kg payload on the reduced plant: identified, the plan made from the 1 and 2 kg
    plans (not a re-timing of the nominal one), its duration within 3 % of the plan with the
    payload known, and much faster than the nominal plan re-timed."""
    plan = family.plans[0]
    law = make_controller("ac", model)
    opts = SimOptions(settle=0.6, hold=0.0)
    plant = ReducedPlant(model.with_payload(1.7))
    no_margin = AdaptOptions(elastic_margin_per_kg=0.0)
    run = simulate(
        plant, law, plan, opts, adapter=PayloadAdapter(law, plan, no_margin, family=family)
    )
    rec = run.meta["adaptation"]
    assert not rec["fell_back"] and "plan family" in rec["replan"], rec
    assert rec["family_payloads_kg"] == [1.0, 2.0]
    known = _plan(model, "pctom_elastic", 1.7)
    assert rec["t_e_adapted"] == pytest.approx(known.duration, rel=0.03)
    retimed = simulate(
        plant,
        law,
        plan,
        opts,
        adapter=PayloadAdapter(
            law, plan, AdaptOptions(elastic_margin_per_kg=0.0, family_step=None)
        ),
    )
    rt = retimed.meta["adaptation"]
    assert rt["replan"].startswith("re-timed") and "family_step None" in rt["no_family"]
    assert rt["t_e_adapted"] > 1.05 * rec["t_e_adapted"]


def test_a_plan_file_gives_back_its_chain_bit_for_bit(family: PlanFamily, tmp_path: Path) -> None:
    """A family planned in this process and one loaded from the cache must give the same
    plan for a payload to the last bit (an adaptive run is the same whoever planned it)."""
    for k, plan in enumerate(family.plans):
        file = tmp_path / f"p{k}.npz"
        plan.save(file)
        back = Trajectory.load(file)
        assert back.chain is not None and plan.chain is not None
        assert back.chain.spline.T == plan.chain.spline.T
        np.testing.assert_array_equal(back.chain.spline.nodes, plan.chain.spline.nodes)
        np.testing.assert_array_equal(back.chain.spline.u, plan.chain.spline.u)
