"""``flexsim reproduce --quick`` end to end, the claim checks on known numbers, and an
interrupted reproduce that leaves only complete files and completes when run again."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

import experiments.reproduce as rep
from experiments.common import Context
from experiments.registry import MODULES
from planners.cases import CASES

CASE_KEYS = ("t_e", "rms_tcp_acc_error", "residual_vibration", "max_abs_Q_A", "max_abs_dQ_A",
             "max_sigma_b_ratio", "max_sigma_b_ratio_est")  # fmt: skip
BOUNDS = {"Q_A": [185.0] * 3, "dQ_A": [1200.0] * 3}


def _case(t_e: float, vib: float, q: float, dq: float, sig: float) -> dict[str, Any]:
    return {"t_e": t_e, "rms_tcp_acc_error": vib, "residual_vibration": vib,
            "max_abs_Q_A": [q, 0.0, 0.0], "max_abs_dQ_A": [0.0, dq, 0.0],
            "max_abs_Q_A_des": [min(q, 185.0)] * 3, "max_abs_dQ_A_des": [min(dq, 1200.0)] * 3,
            "max_sigma_b_ratio": sig, "max_sigma_b_ratio_est": sig}  # fmt: skip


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


def test_quick_reproduce_writes_everything(quick: tuple[Context, dict[str, Any]]) -> None:
    ctx, summary = quick
    on_disk = json.loads((ctx.out / "summary.json").read_text())
    assert set(on_disk["cases"]) == set(CASES)
    for case in CASES:
        m = on_disk["cases"][case]
        assert all(k in m for k in CASE_KEYS), case
        assert m["t_e"] == pytest.approx(ctx.trajectory(case).duration)
        assert (ctx.out / "runs" / f"{case}.npz").stat().st_size > 10_000
    # the planner's physics holds on our robot: faster without the bounds, PTPTOM faster
    c = on_disk["cases"]
    assert c["pctom_none"]["t_e"] < c["pctom_elastic"]["t_e"]
    assert c["ptptom_elastic"]["t_e"] < c["pctom_elastic"]["t_e"]
    assert len(on_disk["claims"]) == 8
    md = (ctx.out / "summary.md").read_text()
    assert "| t_PCTOM, with elastic bounds [s] | 0.797 |" in md
    for mod in MODULES:
        files = on_disk["experiments"][mod]
        for f in files.values():
            assert (ctx.out / mod / f).stat().st_size > 500, (mod, f)
        assert f"({mod}/{files['png']})" in md
    assert not list(ctx.out.rglob(".*.tmp"))
    assert summary["grid"] == 50


def test_figures_from_the_runs(quick: tuple[Context, dict[str, Any]]) -> None:
    """fig16 and fig17 summaries are the PCTOM runs' own numbers (not recomputed elsewhere)."""
    ctx, summary = quick
    for mod, case in (("fig16_bending_stress_none", "pctom_none"),
                      ("fig17_bending_stress_elastic", "pctom_elastic")):  # fmt: skip
        s = json.loads((ctx.out / mod / "summary.json").read_text())
        assert s["case"] == case
        assert s["max_sigma_b_ratio"] == summary["cases"][case]["max_sigma_b_ratio"]
        assert max(s["max_abs_sigma_b_N_mm2"]) == pytest.approx(
            s["max_sigma_b_ratio"] * s["sigma_max_N_mm2"]
        )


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
