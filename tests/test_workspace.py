"""The workspace study: seeded motions that keep their rules, the same table from the pool,
inline and a Dask cluster, resuming, and the summary's answers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flexsim.experiments.study_table import read_rows
from flexsim.experiments.workspace import (
    CASES,
    COLUMNS,
    PROBLEMS,
    WorkspaceConfig,
    WorkspaceMismatchError,
    run_workspace,
)
from flexsim.experiments.workspace_report import analyse, report
from flexsim.model.kinematics import Kinematics
from flexsim.model.params import RobotParams
from flexsim.motion.workspace import Region, sample_motions

CONFIG = WorkspaceConfig(motions=2, seed=5, grid=30)


def test_motions_are_seeded_and_keep_the_region_rules(params: RobotParams) -> None:
    kin = Kinematics.from_params(params)
    a, b = sample_motions(kin, 12, 3), sample_motions(kin, 12, 3)
    assert [m.describe() for m in a] == [m.describe() for m in b]
    assert [m.describe() for m in a] != [m.describe() for m in sample_motions(kin, 12, 4)]
    region = Region()
    lo, hi = kin.reach
    for m in a:
        assert m.length >= region.min_length
        pts = m.start + (m.end - m.start) * np.linspace(0, 1, 101)[:, None]
        r = np.linalg.norm(pts - kin.shoulder, axis=1)
        assert np.all(r <= hi - region.reach_margin + 1e-5) and np.all(r >= lo)
        assert np.all(np.hypot(pts[:, 0], pts[:, 1]) >= region.min_axis_distance - 1e-5)
        for p in (m.start, m.end):
            rho, phi = np.hypot(p[0], p[1]), np.degrees(np.arctan2(p[1], p[0]))
            assert region.radius[0] - 1e-5 <= rho <= region.radius[1] + 1e-5
            assert region.azimuth_deg[0] - 1e-3 <= phi <= region.azimuth_deg[1] + 1e-3
            assert region.height[0] - 1e-5 <= p[2] <= region.height[1] + 1e-5
    with pytest.raises(ValueError, match="number of motions"):
        sample_motions(kin, 0, 1)
    with pytest.raises(ValueError, match="keeps the rules"):
        sample_motions(
            kin, 1, 1, Region(radius=(1.0, 1.01), height=(0.0, 0.01), azimuth_deg=(0.0, 0.1))
        )
    with pytest.raises(ValueError, match="low < high"):
        Region(radius=(1.5, 1.0))


def test_config_checks() -> None:
    with pytest.raises(ValueError, match="motions must be"):
        WorkspaceConfig(motions=0)
    with pytest.raises(ValueError, match="N must be an integer"):
        WorkspaceConfig(grid=2)
    with pytest.raises(ValueError, match="band must be a fraction"):
        WorkspaceConfig(band=1.5)


@pytest.fixture(scope="module")
def pool_table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_workspace(CONFIG, tmp_path_factory.mktemp("pool"), workers=2)


@pytest.mark.slow
def test_six_rows_per_motion_each_with_its_run(pool_table: Path) -> None:
    rows = read_rows(pool_table, list(COLUMNS))
    keys = [(r["motion"], r["problem"], r["case"]) for r in rows]
    assert keys == [(str(m), p, c) for m in range(2) for p in PROBLEMS for c in CASES]
    for r in rows:
        assert r["error"] == "", r["error"]
        assert (pool_table.parent / r["run"]).is_file()
        assert float(r["residual_vibration"]) > 0 and float(r["t_e"]) > 0
        shares = [float(r[f"residual_share_{a}"]) for a in "xyz"]
        assert sum(shares) == pytest.approx(1.0)
        assert float(r["end_mode_hz"]) > 1.0
    by = {(r["motion"], r["problem"], r["case"]): float(r["t_e"]) for r in rows}
    for m in ("0", "1"):
        for p in PROBLEMS:  # the elastic bounds cost time; the mode-aware plan more
            assert by[m, p, "none"] < by[m, p, "elastic"] < by[m, p, "mode_aware"]


@pytest.mark.slow
def test_same_table_inline_and_on_a_dask_cluster(pool_table: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster

    inline = run_workspace(CONFIG, tmp_path / "inline", workers=1)
    assert inline.read_bytes() == pool_table.read_bytes()
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        on_dask = run_workspace(CONFIG, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert on_dask.read_bytes() == pool_table.read_bytes()


@pytest.mark.slow
def test_resume_runs_only_the_missing_motions(pool_table: Path, tmp_path: Path) -> None:
    folder = tmp_path / "resume"
    folder.mkdir()
    lines = pool_table.read_text().splitlines(keepends=True)
    (folder / "table.csv").write_text("".join(lines[:7]) + lines[7][:12])  # motion 0 + a torn line
    (folder / "study.json").write_text((pool_table.parent / "study.json").read_text())
    said: list[str] = []
    run_workspace(CONFIG, folder, workers=1, progress=said.append)
    assert any("1 of 2 motions already in" in s for s in said)
    assert any("1 motions x 6 plans" in s for s in said)
    assert (folder / "table.csv").read_bytes() == pool_table.read_bytes()
    with pytest.raises(WorkspaceMismatchError, match="different workspace study"):
        run_workspace(WorkspaceConfig(motions=3, seed=5, grid=30), folder, workers=1)


@pytest.mark.slow
def test_summary_answers_in_numbers(pool_table: Path) -> None:
    summary = report(CONFIG, pool_table.parent)
    assert [m["id"] for m in summary["motions"]] == [0, 1]
    assert {"start", "end", "length"} <= set(summary["motions"][0])
    run = summary["runs"][0]
    need = {
        "motion",
        "problem",
        "case",
        "t_e",
        "residual_vibration",
        "residual_low",
        "residual_high",
        "stop_error",
        "max_sigma_b_ratio",
        "max_sigma_b_combined_ratio",
        "max_abs_dQ_A",
        "end_mode_hz",
        "end_mode_zeta",
        "run",
    }
    assert need <= set(run)
    saved = json.loads((pool_table.parent / "summary.json").read_text())
    assert saved["analysis"] == json.loads(json.dumps(summary["analysis"]))
    md = (pool_table.parent / "summary.md").read_text()
    assert "elastic plan vibrates less" in md and "mode-aware" in md
    assert (pool_table.parent / "fig_workspace.png").stat().st_size > 10_000


def test_analysis_on_known_rows() -> None:
    """Two motions: the elastic bounds help on one; the mode-aware plan is 20 % slower on
    both and vibrates more than the elastic one on motion 1."""
    rows = []
    values = {
        ("elastic", 0): (1.0, 1.0),
        ("none", 0): (0.8, 2.0),
        ("mode_aware", 0): (1.2, 0.1),
        ("elastic", 1): (2.0, 1.0),
        ("none", 1): (1.6, 0.5),
        ("mode_aware", 1): (2.4, 1.5),
    }
    for p in PROBLEMS:
        for (c, m), (t_e, res) in values.items():
            row = {
                k: 0.5
                for k in (
                    "residual_low",
                    "residual_high",
                    "residual_share_x",
                    "residual_share_y",
                    "residual_share_z",
                    "stop_error",
                    "rms_tcp_acc_error",
                    "max_sigma_b_ratio",
                    "max_sigma_b_combined_ratio",
                    "max_abs_Q_A",
                    "max_abs_dQ_A",
                    "end_mode_hz",
                    "end_mode_zeta",
                )
            }
            row.update(motion=m, problem=p, case=c, t_e=t_e, residual_vibration=res, error="")
            rows.append(row)
    a = analyse(rows, 2)["path"]
    assert a["elastic_reduces_vibration"] == {"motions": 2, "share": 0.5}
    assert a["t_e_over_elastic"]["mode_aware"]["median"] == pytest.approx(1.2)
    assert a["t_e_over_elastic"]["none"]["max"] == pytest.approx(0.8)
    assert a["mode_aware_summary"]["worse_than_elastic"] == [1]
    assert a["mode_aware_summary"]["within_target"] == 1
    assert a["mode_aware"]["residual_vibration"]["max"] == pytest.approx(1.5)
