"""The mismatch study: the same table on the process pool, inline and on a Dask cluster;
resuming; failed samples recorded; the report's numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import flexsim.experiments.mismatch as mm
from flexsim.experiments.mismatch import (
    StudyConfig,
    StudyMismatchError,
    run_study,
    study_trajectories,
)
from flexsim.experiments.mismatch_report import analyse, report
from flexsim.experiments.study_table import read_rows
from flexsim.model.mjcf import SimulationUnstableError

CONFIG = StudyConfig(samples=2, seed=3, cases=("pctom_elastic", "pctom_none"), grid=50)


@pytest.fixture(scope="module")
def pool_table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_study(CONFIG, tmp_path_factory.mktemp("pool"), workers=2)


def test_table_has_one_row_per_sample_and_case(pool_table: Path) -> None:
    rows = read_rows(pool_table)
    assert [(r["sample"], r["case"]) for r in rows] == [
        ("0", "pctom_elastic"),
        ("0", "pctom_none"),
        ("1", "pctom_elastic"),
        ("1", "pctom_none"),
    ]
    assert all(r["error"] == "" for r in rows)
    for r in rows:
        assert 0.0 <= float(r["payload"]) <= 5.0 and float(r["residual_vibration"]) > 0.0
    # the elastic plan is slower; the table states the nominal plan's duration
    assert float(rows[0]["t_e"]) > float(rows[1]["t_e"])


@pytest.mark.slow
def test_same_table_inline_and_on_a_dask_cluster(pool_table: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster

    inline = run_study(CONFIG, tmp_path / "inline", workers=1)
    assert inline.read_bytes() == pool_table.read_bytes()
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        on_dask = run_study(CONFIG, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert on_dask.read_bytes() == pool_table.read_bytes()


def test_resume_skips_finished_samples_and_refuses_another_study(
    pool_table: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "resume"
    folder.mkdir()
    lines = pool_table.read_text().splitlines(keepends=True)
    (folder / "table.csv").write_text("".join(lines[:3]) + lines[3][:10])  # sample 0 + a torn line
    (folder / "study.json").write_text((pool_table.parent / "study.json").read_text())
    said: list[str] = []
    run_study(CONFIG, folder, workers=1, progress=said.append)
    assert any("1 of 2 samples already in" in s for s in said)
    assert any("1 samples x 2 cases" in s for s in said)
    assert (folder / "table.csv").read_bytes() == pool_table.read_bytes()
    other = StudyConfig(samples=3, seed=3, cases=CONFIG.cases, grid=50)
    with pytest.raises(StudyMismatchError, match="holds a different study"):
        run_study(other, folder, workers=1)


def test_a_failing_run_is_recorded_and_the_study_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = mm.run_case

    def flaky(task: Any, trajectory: Any, **kw: Any) -> Any:
        if task.index == 1 and trajectory.meta["case"] == "pctom_none":
            raise SimulationUnstableError("MJCF simulation unstable at t = 0.3 s in joint 'x'")
        return real(task, trajectory, **kw)

    monkeypatch.setattr(mm, "run_case", flaky)
    rows = read_rows(run_study(CONFIG, tmp_path, workers=1))
    bad = [r for r in rows if r["error"]]
    assert [(r["sample"], r["case"]) for r in bad] == [("1", "pctom_none")]
    assert bad[0]["error"].startswith("SimulationUnstableError: MJCF simulation unstable")
    assert bad[0]["residual_vibration"] == "nan"
    assert analyse(rows, CONFIG)["failed"] == {"pctom_elastic": 0, "pctom_none": 1}


def test_report_files_and_robustness_numbers(pool_table: Path) -> None:
    folder = pool_table.parent
    s = report(CONFIG, folder, study_trajectories(CONFIG))
    for f in ("mismatch.png", "worst_case.rrd", "summary.json", "summary.md"):
        assert (folder / f).stat().st_size > 500, f
    rows = read_rows(pool_table)
    with_b = sorted(float(r["residual_vibration"]) for r in rows if r["case"] == "pctom_elastic")
    rob = s["analysis"]["robustness"]["pctom"]["residual_vibration"]
    # two samples: the 95th percentile interpolates between them
    assert rob["p95_with"] == pytest.approx(with_b[0] + 0.95 * (with_b[1] - with_b[0]))
    md = (folder / "summary.md").read_text()
    assert "95th percentile" in md
    # eq. (34) per direction and the tube corner, both directions together (eq. 34')
    corner = s["analysis"]["robustness"]["pctom"]["max_sigma_b_combined_ratio"]
    with_c = sorted(
        float(r["max_sigma_b_combined_ratio"]) for r in rows if r["case"] == "pctom_elastic"
    )
    assert corner["p95_with"] == pytest.approx(with_c[0] + 0.95 * (with_c[1] - with_c[0]))
    assert with_c[0] > 1.0  # the paper's bounds do not keep the corner within sigma_max
    assert "corner stress / sigma_max (eq. 34')" in md
    # the figure names what it shows: readable titles and cases, the chance band of rho
    layout = s["layout"]
    titles = [p["title"] for p in layout]
    assert "residual TCP vibration [m/s^2]" in titles and "max |Q_A| [N m]" in titles
    assert "max tube-corner stress / sigma_max, eq. (34') [1]" in titles
    raw = ("residual_vibration", "rms_tcp_acc_error", "max_sigma_b_ratio", "max_abs_", "max_tcp")
    assert not any(r in t for t in titles for r in raw), titles  # no column names
    rho = [p for p in layout if p["title"].startswith("rank correlation")]
    assert rho and all(p["legend"][0].startswith("chance level, |rho| < ") for p in rho)


def test_adaptive_study_identifies_and_compares(pool_table: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="settle"):
        StudyConfig(samples=2, adaptive=True, settle=0.1)
    config = StudyConfig(
        samples=2, seed=3, cases=("pctom_elastic",), grid=50, adaptive=True, settle=0.6
    )
    folder = tmp_path / "adaptive"
    rows = read_rows(run_study(config, folder, workers=1))
    for r in rows:
        assert abs(float(r["payload_identified_kg"]) - float(r["payload"])) < 0.6
        assert r["fell_back"] in ("0", "1") and float(r["stretch"]) > 0
    if not (pool_table.parent / "summary.json").exists():
        report(CONFIG, pool_table.parent, study_trajectories(CONFIG), replay_worst=False)
    summary = report(
        config, folder, study_trajectories(config), replay_worst=False, compare=[pool_table.parent]
    )
    side = summary["comparison"]
    assert set(side) == {"payload unknown, adaptive", "payload unknown"}
    assert "side by side" in (folder / "summary.md").read_text()


def test_mode_aware_cases_run_in_a_study(tmp_path: Path) -> None:
    """The mode-aware plans are cases of a study like the paper's four:
    planned once by their rule on the nominal model, run on each perturbed robot."""
    cfg = StudyConfig(samples=1, seed=3, cases=("pctom_mode_aware",), grid=30)
    rows = read_rows(run_study(cfg, tmp_path, workers=1))
    assert [r["case"] for r in rows] == ["pctom_mode_aware"] and rows[0]["error"] == ""
    traj = study_trajectories(cfg)["pctom_mode_aware"]
    assert traj.meta["shaper"] and "mode_aware" in traj.meta["origin"]
    assert float(rows[0]["t_e"]) == pytest.approx(traj.duration)
    with pytest.raises(ValueError, match="unknown case"):
        StudyConfig(cases=("pctom_shaped",))


def test_the_chance_band_of_a_rank_correlation_is_below_one() -> None:
    """With few samples the 95 % chance band of |rho| approaches 1 but never passes it (the
    normal approximation 1.96 / sqrt(n - 1) gave 1.13 at 4 samples); with many it is that
    approximation."""
    from flexsim.experiments.mismatch_report import _noise_band

    assert _noise_band(3) == 1.0
    assert 0.9 < _noise_band(4) < 1.0
    assert _noise_band(20) == pytest.approx(0.444, abs=1e-3)  # t(18) = 2.101
    assert _noise_band(1000) == pytest.approx(1.96 / 999**0.5, rel=2e-3)
