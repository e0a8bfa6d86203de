"""``flexsim reproduce --quick`` end to end, the claim checks on known numbers, and an
interrupted reproduce that leaves only complete files and completes when run again."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import flexsim.experiments.reproduce as rep
from flexsim.experiments.common import Context
from flexsim.experiments.registry import MODE_AWARE_MODULES, MODULES
from flexsim.mode_aware import MODE_AWARE_CASES
from flexsim.planners.cases import CASES

CASE_KEYS = (
    "t_e",
    "rms_tcp_acc_error",
    "residual_vibration",
    "max_abs_Q_A",
    "max_abs_dQ_A",
    "max_sigma_b_ratio",
    "max_sigma_b_ratio_est",
    "max_sigma_b_combined_ratio",
)
BOUNDS = {"Q_A": [185.0] * 3, "dQ_A": [1200.0] * 3}


def _case(
    t_e: float, vib: float, q: float, dq: float, sig: float, corner: float | None = None
) -> dict[str, Any]:
    return {
        "t_e": t_e,
        "rms_tcp_acc_error": vib,
        "residual_vibration": vib,
        "max_abs_Q_A": [q, 0.0, 0.0],
        "max_abs_dQ_A": [0.0, dq, 0.0],
        "max_abs_Q_A_des": [min(q, 185.0)] * 3,
        "max_abs_dQ_A_des": [min(dq, 1200.0)] * 3,
        "max_sigma_b_ratio": sig,
        "max_sigma_b_ratio_est": sig,
        "max_sigma_b_combined_ratio": sig if corner is None else corner,
    }


def test_claims_on_the_paper_like_numbers() -> None:
    cases = {
        "pctom_elastic": _case(0.797, 0.1, 185.0, 1200.0, 0.95),
        "pctom_none": _case(0.62, 1.0, 250.0, 3000.0, 1.3),
        "ptptom_elastic": _case(0.648, 0.1, 180.0, 1100.0, 0.9),
        "ptptom_none": _case(0.5, 1.0, 300.0, 9000.0, 1.6),
    }
    claims = rep.check_claims(cases, BOUNDS)
    assert len(claims) == 8 and all(c["holds"] for c in claims), claims
    assert "18.7 % faster" in claims[-1]["evidence"]


def test_the_stress_claim_holds_only_where_eq_34_and_the_corner_hold() -> None:
    """Eq. (34) under sigma_max per direction but the tube corner (both together, eq. 34')
    over it: the claim does not hold, and says which part."""
    cases = {
        "pctom_elastic": _case(0.797, 0.1, 185.0, 1200.0, 0.92, corner=1.31),
        "pctom_none": _case(0.62, 1.0, 250.0, 3000.0, 1.3, corner=1.9),
        "ptptom_elastic": _case(0.648, 0.1, 180.0, 1100.0, 0.9),
        "ptptom_none": _case(0.5, 1.0, 300.0, 9000.0, 1.6),
    }
    (stress,) = [c for c in rep.check_claims(cases, BOUNDS) if "sigma_b" in c["claim"]]
    assert not stress["holds"] and stress["holds_eq34"] and not stress["holds_corner"]
    assert stress["evidence"].startswith("eq. (34) holds, the corner does not")
    cases["pctom_elastic"] = _case(0.797, 0.1, 185.0, 1200.0, 0.92, corner=0.97)
    (stress,) = [c for c in rep.check_claims(cases, BOUNDS) if "sigma_b" in c["claim"]]
    assert stress["holds"] and stress["evidence"].startswith("both hold")


def test_mode_aware_checks_name_what_misses() -> None:
    def planned(case: dict[str, Any], excess: float) -> dict[str, Any]:
        return {**case, "planner": {"violations_pct": {"Q_A": excess}}}

    cases = {
        "pctom_elastic": _case(0.75, 1.5, 185.0, 1200.0, 0.92),
        "pctom_none": _case(0.6, 4.0, 250.0, 3000.0, 1.3),
        "ptptom_elastic": _case(0.62, 4.7, 185.0, 1200.0, 0.9),
        "ptptom_none": _case(0.49, 10.0, 300.0, 9000.0, 1.6),
        # meets every target
        "pctom_mode_aware": planned(_case(0.80, 0.2, 185.0, 1210.0, 0.92), 0.01),
        # 1.2 m/s^2 (over 0.3, only 8.3x), 20 % slower, dQ_A at 130 %, plan within 100.2 %
        "ptptom_mode_aware": planned(_case(0.744, 1.2, 185.0, 1560.0, 0.9), 0.2),
    }
    pc, ptp = rep.check_mode_aware(cases, BOUNDS)
    assert pc["holds"] and all(pc["checks"].values())
    assert not ptp["holds"]
    failed = {k for k, ok in ptp["checks"].items() if not ok}
    assert failed == {"residual_vibration", "reduction", "time_ratio", "dQ_A_ratio"}
    over = dict(cases, ptptom_mode_aware=planned(_case(0.744, 1.2, 185.0, 1560.0, 0.9, 1.04), 0.2))
    (_, ptp) = rep.check_mode_aware(over, BOUNDS)
    assert not ptp["checks"]["corner_ratio"] and "corner stress 1.040 sigma_max" in ptp["evidence"]
    assert "+20.0 % against the elastic plan" in ptp["evidence"]
    assert "130 % of its bound (axis 2)" in ptp["evidence"]


def test_claims_that_fail_say_so_and_why() -> None:
    cases = {
        "pctom_elastic": _case(0.75, 0.9, 185.0, 1600.0, 0.92),  # dQ_A 33 % over
        "pctom_none": _case(0.6, 1.2, 250.0, 3000.0, 1.3),  # vibration only 1.3x larger
        "ptptom_elastic": _case(0.74, 0.1, 180.0, 1100.0, 0.9),  # 1.3 % faster only
        "ptptom_none": _case(0.5, 1.0, 300.0, 9000.0, 1.6),
    }
    by_claim = {c["claim"]: c for c in rep.check_claims(cases, BOUNDS)}
    vib = by_claim["PCTOM: much smaller vibration with the elastic bounds"]
    assert not vib["holds"] and "(1.3x)" in vib["evidence"]
    dq = by_claim["PCTOM: |dQ_A| within its bound with the elastic bounds, above it without"]
    assert not dq["holds"] and "133.3 % (axis 2)" in dq["evidence"]
    assert "excess is the real robot's deviation" in dq["evidence"]
    assert by_claim["PCTOM: |Q_A| within its bound with the elastic bounds, above it without"][
        "holds"
    ]
    assert not by_claim["PTPTOM faster than PCTOM by roughly the paper's 18.7 %"]["holds"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Context, dict[str, Any]]:
    ctx = Context(tmp_path_factory.mktemp("reproduce"), quick=True)
    return ctx, rep.reproduce(ctx)


@pytest.mark.slow
def test_quick_reproduce_writes_everything(quick: tuple[Context, dict[str, Any]]) -> None:
    ctx, summary = quick
    on_disk = json.loads((ctx.out / "summary.json").read_text())
    assert set(on_disk["cases"]) == set(CASES + MODE_AWARE_CASES)
    for case in CASES + MODE_AWARE_CASES:
        m = on_disk["cases"][case]
        assert all(k in m for k in CASE_KEYS), case
        assert m["t_e"] == pytest.approx(ctx.trajectory(case).duration)
        assert (ctx.out / "runs" / f"{case}.npz").stat().st_size > 10_000
    # the planner's physics holds on our robot: faster without the bounds, PTPTOM faster
    c = on_disk["cases"]
    assert c["pctom_none"]["t_e"] < c["pctom_elastic"]["t_e"]
    assert c["ptptom_elastic"]["t_e"] < c["pctom_elastic"]["t_e"]
    assert len(on_disk["claims"]) == 8
    assert [m["claim"].split(":")[0] for m in on_disk["mode_aware"]] == [
        "PCTOM mode-aware",
        "PTPTOM mode-aware",
    ]
    # the mode-aware plans: the paper's bounds plus d2Q_A and a shaper, all on their samples
    for case in MODE_AWARE_CASES:
        plan = on_disk["cases"][case]["planner"]
        assert "ddQ_A" in plan["limits"] and plan["shaper"]["modes"]
        assert max(plan["violations_pct"].values()) <= 0.5
    md = (ctx.out / "summary.md").read_text()
    assert "| t_PCTOM, with elastic bounds [s] | 0.797 |" in md
    assert "## Mode-aware plans" in md and "| ptptom_mode_aware |" in md
    for mod in MODULES + MODE_AWARE_MODULES:
        files = on_disk["experiments"][mod]
        for f in files.values():
            assert (ctx.out / mod / f).stat().st_size > 500, (mod, f)
        assert f"({mod}/{files['png']})" in md
    assert not list(ctx.out.rglob(".*.tmp"))
    assert summary["grid"] == 50


@pytest.mark.slow
def test_figures_from_the_runs(quick: tuple[Context, dict[str, Any]]) -> None:
    """fig16 and fig17 summaries are the PCTOM runs' own numbers (not recomputed elsewhere)."""
    ctx, summary = quick
    for mod, case in (
        ("fig16_bending_stress_none", "pctom_none"),
        ("fig17_bending_stress_elastic", "pctom_elastic"),
    ):
        s = json.loads((ctx.out / mod / "summary.json").read_text())
        assert s["case"] == case
        assert s["max_sigma_b_ratio"] == summary["cases"][case]["max_sigma_b_ratio"]
        assert max(s["max_abs_sigma_b_N_mm2"]) == pytest.approx(
            s["max_sigma_b_ratio"] * s["sigma_max_N_mm2"]
        )


@pytest.mark.slow
def test_interrupted_reproduce_leaves_complete_files_and_completes(
    quick: tuple[Context, dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ctx = dataclasses.replace(quick[0], out=tmp_path)  # shares the plans and runs
    real = rep.run_experiment

    def interrupted(name: str, c: Context) -> dict[str, Any]:
        if name == "fig09_ptptom_acc_none":
            raise KeyboardInterrupt
        return real(name, c)

    monkeypatch.setattr(rep, "MODULES", MODULES[2:6])  # fig07 ... fig10: enough to interrupt
    monkeypatch.setattr(rep, "MODE_AWARE_MODULES", ())
    monkeypatch.setattr(rep, "run_experiment", interrupted)
    with pytest.raises(KeyboardInterrupt):
        rep.reproduce(ctx)
    assert not list(tmp_path.rglob(".*.tmp"))
    assert not (tmp_path / "summary.md").exists()
    assert (tmp_path / "fig08_ptptom_acc_elastic" / "summary.json").exists()
    assert not (tmp_path / "fig09_ptptom_acc_none").exists()
    monkeypatch.setattr(rep, "run_experiment", real)
    rep.reproduce(ctx)
    assert (tmp_path / "summary.md").exists()
    assert (tmp_path / "fig10_pctom_acc_elastic" / "fig10_pctom_acc_elastic.pdf").exists()


@pytest.mark.slow
def test_a_write_failure_removes_what_reproduce_wrote(
    quick: tuple[Context, dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A full disk at fig09's PDF: exit with the error naming the file, and the folder holds
    none of the figures, run logs or summaries this run wrote, nor the old summary that would
    describe them; the user's own file stays."""
    import errno

    from flexsim.experiments import common

    ctx = dataclasses.replace(quick[0], out=tmp_path)  # shares the plans and runs
    (tmp_path / "notes.txt").write_text("mine")
    for name in ("summary.json", "summary.md"):  # an earlier reproduce of this configuration
        (tmp_path / name).write_text(json.dumps({"config": None}))
    real = common.atomic_write

    def full_at_fig09(path: Path, *a: object, **k: object) -> object:
        if Path(path).name == "fig09_ptptom_acc_none.pdf":
            raise OSError(errno.ENOSPC, f"cannot write {path}: No space left on device")
        return real(path, *a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(rep, "MODULES", MODULES[2:6])  # fig07 ... fig10
    monkeypatch.setattr(rep, "MODE_AWARE_MODULES", ())
    monkeypatch.setattr(common, "atomic_write", full_at_fig09)
    said: list[str] = []
    monkeypatch.setattr(ctx, "say", said.append)
    with pytest.raises(OSError, match=r"cannot write .*fig09_ptptom_acc_none\.pdf: No space"):
        rep.reproduce(ctx)
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert left == ["notes.txt"], left
    assert any(m.startswith("removed the ") and "files this run had written" in m for m in said)


#: the with / without pairs of figs. 8-17 (and the mode-aware figures with their kind's pair)
PAIRS = (
    ("fig08_ptptom_acc_elastic", "fig09_ptptom_acc_none", "fig08ma_ptptom_acc_mode_aware"),
    ("fig10_pctom_acc_elastic", "fig11_pctom_acc_none", "fig10ma_pctom_acc_mode_aware"),
    ("fig12_ptptom_torque_elastic", "fig13_ptptom_torque_none", "fig12ma_ptptom_torque_mode_aware"),
    ("fig14_pctom_torque_elastic", "fig15_pctom_torque_none", "fig14ma_pctom_torque_mode_aware"),
    ("fig17_bending_stress_elastic", "fig16_bending_stress_none"),
)
#: legend entries each kind of figure must have (prefixes)
LEGENDS = {
    "acc": ("desired", "measured", "motion"),
    "torque": ("true (gear spring)", "estimated", "desired", "$\\pm$bound", "motion"),
    "stress": (
        "from the simulated beam moment",
        "from IMUs",
        "$\\pm\\sigma_{max}$ = 122.7",
        "motion",
        "corner",
    ),
}


def _layout(ctx: Context, mod: str) -> list[dict[str, Any]]:
    return json.loads((ctx.out / mod / "summary.json").read_text())["layout"]


@pytest.mark.slow
def test_figure_pairs_share_y_limits_and_name_every_curve(
    quick: tuple[Context, dict[str, Any]],
) -> None:
    ctx, _ = quick
    for group in PAIRS:
        first = _layout(ctx, group[0])
        kind = next(k for k in LEGENDS if k in group[0])
        for j, mod in enumerate(group):
            layout = _layout(ctx, mod)
            if j < 2:  # the pair: the same limits
                assert [p["ylim"] for p in layout] == [p["ylim"] for p in first], mod
            else:  # the mode-aware figure: the pair's, widened only to fit its own run (its
                # own panels beyond the pair's, d2Q_A, have no counterpart)
                own = {p["ylabel"]: p for p in layout}
                for q in first:
                    p = own[q["ylabel"]]
                    assert p["ylim"][0] <= q["ylim"][0] and p["ylim"][1] >= q["ylim"][1], mod
            for panel in layout:
                for entry in LEGENDS[kind]:
                    assert any(e.startswith(entry) for e in panel["legend"]), (mod, entry)
            s = json.loads((ctx.out / mod / "summary.json").read_text())
            assert s["quick"] is True and s["provenance"]["dependencies"]["mujoco"]
    # fig. 5 / 6: one figure legend each (above the panels), with the series of the figure
    assert set(_layout(ctx, "fig06_control")[0]["legend"]) >= {"desired", "PD"}
    assert "sim (reduced model)" in _layout(ctx, "fig05_model_verification")[0]["legend"]


@pytest.mark.slow
def test_figure_labels_and_peaks(quick: tuple[Context, dict[str, Any]]) -> None:
    """The accelerations name their sensor (2a1, 3a2), the torque summaries' peak ratios are the
    runs' peaks over the bounds, the corner panel names its stress."""
    ctx, summary = quick
    labels = [p["ylabel"] for p in _layout(ctx, "fig08_ptptom_acc_elastic")]
    assert {lab[:10] for lab in labels} == {"${}_2a_{1,", "${}_3a_{2,"}
    s = json.loads((ctx.out / "fig12_ptptom_torque_elastic" / "summary.json").read_text())
    run = summary["cases"]["ptptom_elastic"]
    assert s["peak_Q_A_ratio"] == pytest.approx(
        max(q / b for q, b in zip(run["max_abs_Q_A"], s["bounds"]["Q_A"], strict=True))
    )
    assert s["peak_dQ_A_ratio"] > 0
    assert s["peak_ddQ_A_planned_ratio"] is None  # no d2Q_A bound in the paper's plans
    ma = json.loads((ctx.out / "fig12ma_ptptom_torque_mode_aware" / "summary.json").read_text())
    # the mode-aware plan keeps its d2Q_A bound, as its dense-sample check allows (< 1 %)
    assert 0.5 < ma["peak_ddQ_A_planned_ratio"] < 1.01
    corner = _layout(ctx, "fig16_bending_stress_none")[3]
    assert corner["ylabel"].startswith("$\\sigma_{corner}$")


@pytest.mark.slow
def test_one_recording_per_compared_pair(quick: tuple[Context, dict[str, Any]]) -> None:
    """The with / without pair of a kind in one recording (each run labelled by its case, with
    its own desired signals), the mode-aware case with its pair in another; every figure of
    those cases links to it."""
    ctx, _ = quick
    shared = {
        "pctom": (
            "fig10_pctom_acc_elastic",
            "fig11_pctom_acc_none",
            "fig14_pctom_torque_elastic",
            "fig17_bending_stress_elastic",
            "fig16_bending_stress_none",
        ),
        "ptptom_mode_aware": ("fig08ma_ptptom_acc_mode_aware", "fig12ma_ptptom_torque_mode_aware"),
    }
    for stem, mods in shared.items():
        links = {
            json.loads((ctx.out / m / "summary.json").read_text())["files"]["rrd"] for m in mods
        }
        assert links == {f"../runs/{stem}.rrd"}
        for m in mods:
            assert not list((ctx.out / m).glob("*.rrd"))
    listing = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "print", str(ctx.out / "runs" / "pctom.rrd")],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    for series in ("pctom_elastic_true", "pctom_none_true", "pctom_elastic_des", "pctom_none_des"):
        assert f"/plots/Q_A/axis1/{series} " in listing, series
    # rerun's own check of every recording of the run
    for rrd in sorted((ctx.out / "runs").glob("*.rrd")):
        subprocess.run(
            [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)],
            capture_output=True,
            text=True,
            timeout=300,
            check=True,
        )


@pytest.mark.slow
def test_every_figure_has_a_title_labels_and_legend_and_no_text_off_its_canvas(
    quick: tuple[Context, dict[str, Any]],
) -> None:
    ctx, _ = quick
    for mod in (*MODULES, *MODE_AWARE_MODULES):
        s = json.loads((ctx.out / mod / "summary.json").read_text())
        canvas, layout = s["canvas"], s["layout"]
        assert canvas["suptitle"].startswith("Fig. "), mod
        assert canvas["off_canvas"] == [], (mod, canvas["off_canvas"])
        for panel in layout:
            assert panel["ylabel"].strip() and panel["legend"], (mod, panel)
    # the mode-aware torque figures draw the d2Q_A bound they add, with the planned d2Q_A
    for mod in ("fig12ma_ptptom_torque_mode_aware", "fig14ma_pctom_torque_mode_aware"):
        s = json.loads((ctx.out / mod / "summary.json").read_text())
        dd = [p for p in s["layout"] if "ddot{Q}" in p["ylabel"]]
        assert len(dd) == 3, (mod, [p["ylabel"] for p in s["layout"]])
        bound = s["bounds"]["ddQ_A"]
        for i, panel in enumerate(dd):
            assert panel["ylim"][1] == pytest.approx(1.15 * bound[i])
        assert any("bound" in e and "ddot" in e for e in dd[0]["legend"])
        assert 0.9 < s["peak_ddQ_A_planned_ratio"] < 1.01
