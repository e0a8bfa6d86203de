"""Plans with an input shaper inside (flexsim.planners.stages.solve_shaped), the d2Q_A bound,
bounds from the command line, post-hoc shaping and the jerk-limited baseline."""

from __future__ import annotations

import numpy as np
import pytest

from flexsim.cli import main
from flexsim.model.params import RobotParams
from flexsim.model.reduced import ReducedModel
from flexsim.motion.path import Path
from flexsim.motion.shaping import ShapedChain, Shaper, make_shaper, residual_ratio
from flexsim.planners.pctom import plan_pctom
from flexsim.planners.posthoc import shape_plan
from flexsim.planners.problem import PlannerOptions, check_limits
from flexsim.planners.ptptom import plan_ptptom
from flexsim.planners.results import PlanResult
from flexsim.planners.ruckig_baseline import ruckig_trajectory

N_FAST = 50
SHAPER = make_shaper("zvd", 13.95, 0.077)


@pytest.fixture(scope="module")
def ends(model: ReducedModel, params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    return model.kinematics.ik(params.path.start), model.kinematics.ik(params.path.end)


@pytest.fixture(scope="module")
def shaped(
    model: ReducedModel, line: Path, ends: tuple[np.ndarray, np.ndarray]
) -> dict[str, PlanResult]:
    opts = PlannerOptions(N=N_FAST, shaper=SHAPER, limits={"ddQ_A": 2.5e4})
    return {
        "pctom": plan_pctom(model, line, opts),
        "ptptom": plan_ptptom(model, opts, start_q=ends[0], end_q=ends[1]),
    }


@pytest.mark.parametrize("kind", ["pctom", "ptptom"])
def test_shaped_plan_keeps_every_bound_on_what_the_robot_receives(
    shaped: dict[str, PlanResult], kind: str
) -> None:
    res = shaped[kind]
    # every bound, d2Q_A included, on the shaped trajectory's own dense (0.4 ms) samples
    assert set(res.violations_pct) == {"Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A", "ddQ_A"}
    assert max(res.violations_pct.values()) <= 0.5, res.violations_pct
    meta = res.trajectory.meta["shaper"]
    assert meta["requested"] == SHAPER.describe()
    assert meta["frequency_error"] <= 1e-2
    # the received trajectory is the realised shaper applied to the planned chain
    assert res.unshaped is not None
    used = Shaper(np.asarray(meta["amplitudes"]), np.asarray(meta["delays_s"]))
    assert residual_ratio(used, 13.95, 0.077)[0] < 0.01
    chain = ShapedChain(res.unshaped.derivatives, res.unshaped.T, used)
    assert chain.duration == pytest.approx(res.t_e, rel=1e-12)
    t = np.linspace(0.0, res.t_e, 997)
    y, x = res.spline.derivatives(t), chain.derivatives(t)
    for j in range(4):
        np.testing.assert_allclose(y[j], x[j], atol=1e-9 * (1 + np.abs(x[j]).max()))
    assert res.boundary_error < 1e-8
    if kind == "pctom":
        assert res.path_deviation_m < 1e-9  # sigma shaped: the TCP stays on the path
        assert np.all(res.trajectory.sigma[:, 1] >= -1e-9)


def test_warm_start_of_a_shaped_plan_solves_on_its_grid(
    model: ReducedModel, ends: tuple[np.ndarray, np.ndarray], shaped: dict[str, PlanResult]
) -> None:
    prev = shaped["ptptom"]
    opts = PlannerOptions(N=N_FAST, shaper=SHAPER, limits={"ddQ_A": 2.5e4, "Q_A": 183.0})
    res = plan_ptptom(model, opts, start_q=ends[0], end_q=ends[1], warm_start=prev)
    rounds = res.trajectory.meta["shaper"]["rounds"]
    assert rounds[0]["N"] == prev.trajectory.meta["N"]  # the earlier plan's grid, no estimate
    assert res.info.iterations < prev.info.iterations
    assert res.t_e > prev.t_e  # a tighter bound takes longer
    assert max(res.violations_pct.values()) <= 0.5


def test_d2Q_A_bound_alone(model: ReducedModel, line: Path) -> None:
    res = plan_pctom(model, line, PlannerOptions(N=N_FAST, limits={"ddQ_A": 3e4}))
    # bounded at nodes, mid-points and both sides of each node; between them on this coarse
    # grid d2Q_A overshoots by up to 1 % (0.03 % at N = 200)
    assert res.violations_pct["ddQ_A"] <= 1.0
    assert np.max(np.abs(model.flat_outputs(res.trajectory.z)["ddQ_A"])) <= 3e4 * 1.01
    free = plan_pctom(model, line, PlannerOptions(N=N_FAST))
    assert res.t_e > free.t_e


def test_limit_checks_name_the_bad_value() -> None:
    assert check_limits({"Q_A": 150})["Q_A"] == (150.0, 150.0, 150.0)
    assert check_limits({"dQ_A": [900, 1000, 1100]})["dQ_A"] == (900.0, 1000.0, 1100.0)
    with pytest.raises(ValueError, match="unknown bound 'Q_X'; valid: Q_M_motor"):
        check_limits({"Q_X": 1.0})
    with pytest.raises(ValueError, match="bound Q_A must be one or three positive"):
        check_limits({"Q_A": -3.0})
    with pytest.raises(ValueError, match="bound dQ_A must be one or three positive"):
        check_limits({"dQ_A": [1.0, 2.0]})
    with pytest.raises(ValueError, match="must be a number or 3 numbers"):
        check_limits({"Q_A": "abc"})


@pytest.mark.parametrize(
    ("arg", "message"),
    [
        ("Q_X=3", "unknown bound 'Q_X'"),
        ("Q_A=-1", "bound Q_A must be one or three positive"),
        ("Q_A=abc", "--limit Q_A: not a number"),
        ("Q_A", "--limit must be NAME=VALUE"),
        ("sigma_corner=-1", "bound sigma_corner must be one positive finite number"),
        ("sigma_corner=1,2", "bound sigma_corner must be one positive finite number"),
        ("M_corner=1,2,3", "bound M_corner must be one or two (beam 1, beam 2) positive"),
    ],
)
def test_cli_limit_errors(
    arg: str, message: str, tmp_path: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "p.npz"  # type: ignore[operator]
    assert main(["plan", "ptptom", "--grid", "8", "--limit", arg, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_cli_plan_with_limit_and_shaper(
    tmp_path: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    out = tmp_path / "p.npz"  # type: ignore[operator]
    code = main(
        [
            "plan",
            "pctom",
            "--grid",
            "20",
            "--limit",
            "Q_A=170",
            "--limit",
            "ddQ_A=3e4",
            "--shaper",
            "zv",
            "--shaper-freq",
            "14",
            "--json",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["limits"]["Q_A"] == [170.0] * 3 and summary["limits"]["ddQ_A"] == [3e4] * 3
    assert summary["shaper"]["requested"]["modes"][0]["frequency_hz"] == 14.0
    assert summary["out"] == str(out) and out.exists()


def test_posthoc_shaping_reports_its_bound_excess(model: ReducedModel, line: Path) -> None:
    res = plan_pctom(model, line, PlannerOptions(N=N_FAST, elastic_limits=False))
    traj = shape_plan(model, res, SHAPER)
    assert traj.duration == pytest.approx(res.t_e + SHAPER.duration, abs=4e-4)
    viol = traj.meta["posthoc_violations_pct"]
    assert set(viol) == {"Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A"}
    assert viol["Q_A"] > 0  # the unbounded plan exceeds |Q_A| whatever shaping does
    # a shaped path parameter: the TCP stays on the path
    assert traj.sigma is not None
    assert np.max(np.linalg.norm(traj.tcp - line.points(traj.sigma[:, 0]), axis=1)) < 1e-9


def test_ruckig_baseline_keeps_its_limits(
    model: ReducedModel, params: RobotParams, ends: tuple[np.ndarray, np.ndarray]
) -> None:
    acc = np.array([20.0, 20.0, 30.0])
    traj = ruckig_trajectory(model, *ends, acc)
    lim = params.limits
    np.testing.assert_allclose(traj.q_A[[0, -1]], np.stack(ends), atol=1e-9)
    np.testing.assert_allclose(traj.dq_A[[0, -1]], 0.0, atol=1e-9)
    assert np.all(np.abs(traj.dq_A) <= lim.dq_M * (1 + 1e-9))
    assert np.all(np.abs(traj.ddq_A) <= acc * (1 + 1e-9))
    assert np.all(np.abs(traj.d3q_A) <= lim.d3q_A * (1 + 1e-6))
    with pytest.raises(ValueError, match="max_acceleration must be 3 positive"):
        ruckig_trajectory(model, *ends, [1.0, 0.0, 1.0])
