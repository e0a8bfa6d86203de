"""Figures 5 and 6 end to end: files, summary keys, and the claims their summaries make."""

from __future__ import annotations

import json

import pytest

from flexsim.experiments.common import Context
from flexsim.experiments.registry import run_experiment


@pytest.fixture(scope="module")
def ctx(tmp_path_factory: pytest.TempPathFactory) -> Context:
    return Context(tmp_path_factory.mktemp("results"))


def _files(ctx: Context, name: str) -> dict[str, object]:
    folder = ctx.out / name
    for suffix in (".png", ".rrd"):
        assert (folder / f"{name}{suffix}").stat().st_size > 1000
    return json.loads((folder / "summary.json").read_text())


def test_fig05_sim_vs_meas(ctx: Context) -> None:
    """The reduced model ("sim") against the MJCF robot ("meas") under PD: normalised RMS
    differences of the TCP accelerations measured 0.80 / 2.86 / 0.49 % (x, y, z; 2026-12-18)."""
    run_experiment("fig05", ctx)
    s = _files(ctx, "fig05_model_verification")
    d = s["nrms_a2_difference"]
    assert isinstance(d, dict) and set(d) == {"x", "y", "z"}
    assert 0 < d["x"] < 0.015 and 0 < d["y"] < 0.04 and 0 < d["z"] < 0.01, d


def test_fig06_pd_vs_ac(ctx: Context) -> None:
    run_experiment("fig06", ctx)
    s = _files(ctx, "fig06_control")
    err, resid = s["rms_tcp_acc_error"], s["residual_vibration"]
    assert isinstance(err, dict) and isinstance(resid, dict)
    assert err["pd"] > 5 * err["ac"] and resid["pd"] > 5 * resid["ac"]


def test_unknown_experiment(ctx: Context) -> None:
    with pytest.raises(ValueError, match="unknown experiment 'fig99'; valid: fig05, fig06"):
        run_experiment("fig99", ctx)


def test_results_folder_written_atomically(ctx: Context) -> None:
    """A figure's folder holds its files and no temporary one (atomic writes rename theirs)."""
    if not (ctx.out / "fig06_control" / "summary.json").exists():  # run alone
        run_experiment("fig06", ctx)
    files = [p for p in ctx.out.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"fig06_control.png", "fig06_control.rrd", "summary.json"}
    assert not [p for p in files if p.name.startswith(".")], files


def test_figure_canvas_names_a_title_cut_at_the_edges() -> None:
    import matplotlib.pyplot as plt

    from flexsim.experiments.common import figure_canvas

    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot([0, 1], [0, 1])
    ax.set_ylabel("y")
    fig.suptitle("Fig. 99: " + "a title far too long for a figure this narrow " * 3)
    canvas = figure_canvas(fig)
    assert canvas["suptitle"].startswith("Fig. 99")
    assert [o["what"][:7] for o in canvas["off_canvas"] if o["what"].startswith("Fig")] == [
        "Fig. 99"
    ]
    fig.suptitle("Fig. 99: short")
    fig.tight_layout()
    assert figure_canvas(fig)["off_canvas"] == []
    plt.close(fig)
