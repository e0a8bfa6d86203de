"""Figures 5 and 6 end to end: files, summary keys, and the claims their summaries make."""

from __future__ import annotations

import json
from pathlib import Path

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
    """Measured normalised RMS differences 1.3 / 7.1 / 2.1 % (x, y, z)."""
    run_experiment("fig05", ctx)
    s = _files(ctx, "fig05_model_verification")
    d = s["nrms_a2_difference"]
    assert isinstance(d, dict) and all(0 < v < 0.15 for v in d.values())


def test_fig06_pd_vs_ac(ctx: Context) -> None:
    run_experiment("fig06", ctx)
    s = _files(ctx, "fig06_control")
    err, resid = s["rms_tcp_acc_error"], s["residual_vibration"]
    assert isinstance(err, dict) and isinstance(resid, dict)
    assert err["pd"] > 5 * err["ac"] and resid["pd"] > 5 * resid["ac"]


def test_unknown_experiment(ctx: Context) -> None:
    with pytest.raises(ValueError, match="unknown experiment 'fig99'; valid: fig05, fig06"):
        run_experiment("fig99", ctx)


def test_results_folder_written_atomically(ctx: Context, tmp_path: Path) -> None:
    assert not list(ctx.out.rglob(".*.tmp"))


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
