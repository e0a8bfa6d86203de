"""``flexsim pareto``: motion time against residual vibration, for every way this project has of
planning the paper's two motions, each point one closed-loop run (AC on the MJCF robot).

Families (``problem`` "path": along the line of eq. 32; "ptp": between its end points):

* ``elastic``: the paper's formulation with the |Q_A| and |dQ_A| bounds scaled together
  (:data:`ELASTIC_SCALES`; 1 is the paper's 185 N m / 1200 N m/s), each plan warm-started from
  its neighbour's solution;
* ``shaped``: the time-optimal plan without the elastic bounds, shaped after planning with ZV /
  ZVD / EI at the end pose's lightly damped closed-loop modes (:mod:`flexsim.planners.posthoc`: the
  practitioner's baseline, its bound excess reported);
* ``elastic_ddQ``: the elastic bounds and a bound on d2Q_A/dt2 (:data:`DDQ_BOUNDS`), no shaper;
* ``elastic_shaped``: the elastic bounds with the shaper planned in
  (:func:`flexsim.planners.stages.solve_shaped`), without and with a d2Q_A bound; the
  mode-aware plans (:mod:`flexsim.mode_aware`) are two of these points;
* ``polynomial`` (path only): the degree-9 rest-to-rest reference at multiples of the shortest
  duration that keeps the paper's bounds;
* ``jerk_limited`` (ptp only): Ruckig with the paper's speed and jerk bounds, acceleration
  limits at fractions of what the time-optimal plan uses (:mod:`flexsim.planners.ruckig_baseline`);
* ``toppra``: TOPP-RA's second-order time-optimal parametrisation, with and without the |Q_A|
  bound (for ptp along the straight line in joint space).

Writes ``<out>/pareto/``: ``summary.json`` (``points``: problem, family, label, t_e,
residual_vibration, rms_tcp_acc_error, max_sigma_b_ratio, max_sigma_b_combined_ratio,
max_abs_dQ_A, run, and bound_excess_pct: the reference's own worst excess over the paper's
bounds), ``summary.md`` (the answers: per residual level, the fastest family; what the elastic
bounds cost against shaping), ``fig18_pareto.png`` / ``.pdf`` and ``runs/`` (every run log).
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from flexsim.analysis.metrics import case_metrics
from flexsim.experiments.common import Context, save_figure
from flexsim.infra.atomic import atomic_write_text, clean_stale, undone_on_write_failure
from flexsim.infra.progress import steps
from flexsim.mode_aware import ModeAwareRule, mode_aware_options, mode_shaper
from flexsim.motion.trajectory import Trajectory
from flexsim.planners.bounds import dense_check, minimal_polynomial_duration, plan_limits
from flexsim.planners.cases import cached_plan
from flexsim.planners.polynomial import PathPolynomial, polynomial_trajectory
from flexsim.planners.posthoc import shape_plan
from flexsim.planners.problem import PlannerOptions
from flexsim.planners.results import PlanResult
from flexsim.planners.ruckig_baseline import ruckig_trajectory
from flexsim.planners.toppra_baseline import plan_toppra, plan_toppra_joint, toppra_trajectory

__all__ = ["DDQ_BOUNDS", "ELASTIC_SCALES", "FAMILIES", "LEVELS", "pareto", "pareto_front"]

FAMILIES = (
    "elastic",
    "elastic_ddQ",
    "shaped",
    "elastic_shaped",
    "polynomial",
    "jerk_limited",
    "toppra",
)
#: factors on the paper's |Q_A| and |dQ_A| bounds (full run; quick: every other one)
ELASTIC_SCALES = (0.7, 0.85, 1.0, 1.25, 1.6, 2.2)
#: d2Q_A bounds of the elastic_shaped family [N m/s^2] (None: no bound)
DDQ_BOUNDS: tuple[float | None, ...] = (None, 3.0e4, 2.5e4, 2.0e4)
#: residual-vibration levels the summary answers at [m/s^2]
LEVELS = (0.3, 1.0, 3.0)
#: a reference whose worst excess over the paper's bounds is at most this [% of the bound]
#: keeps them (the plans' own dense-sample excess is below 0.1 %)
BOUND_KEPT_PCT = 0.5
PAPER_BOUNDS = ("Q_M_motor", "dq_M", "d3q_A", "Q_A", "dQ_A")
PROBLEMS = {"path": "pctom", "ptp": "ptptom"}


@dataclass(frozen=True)
class _Point:
    problem: str
    family: str
    label: str
    trajectory: Trajectory


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "_", text).strip("_")


def _excess(ctx: Context, traj: Trajectory) -> float:
    """Worst excess of a reference over the paper's bounds (elastic ones included) [%]."""
    return max(dense_check(ctx.model, traj.z, PAPER_BOUNDS).values())


def _plan(
    ctx: Context, case: str, opts: PlannerOptions, label: str, warm: PlanResult | None = None
) -> tuple[Trajectory, PlanResult | None]:
    """A sweep point's plan, from the plan cache under ``label`` when it is there."""
    return cached_plan(
        ctx.model,
        case,
        opts,
        use_cache=ctx.use_cache,
        progress=ctx.progress,
        label=f"pareto-{_slug(label)}",
        warm_start=warm,
    )


def _elastic(ctx: Context, kind: str, scales: tuple[float, ...]) -> Iterator[_Point]:
    lim = ctx.params.limits
    problem = next(p for p, k in PROBLEMS.items() if k == kind)
    # from the paper's bounds outwards, each plan from its neighbour's solution
    order = sorted(scales, key=lambda s: (abs(math.log(s)), s))
    done: dict[float, PlanResult | None] = {}
    for s in order:
        nearer = [d for d in done if (d - 1.0) * (s - 1.0) >= 0 and abs(d - 1.0) < abs(s - 1.0)]
        warm = done[max(nearer, key=lambda d: abs(d - 1.0))] if nearer else None
        opts = PlannerOptions(
            N=ctx.grid, limits={"Q_A": (lim.Q_A * s).tolist(), "dQ_A": (lim.dQ_A * s).tolist()}
        )
        label = f"Q_A,dQ_A x{s:g}"
        traj, res = _plan(ctx, f"{kind}_elastic", opts, f"{kind}-{label}", warm)
        done[s] = res if res is not None else done.get(s)
        yield _Point(problem, "elastic", label, traj)


def _shaped(ctx: Context, kind: str) -> Iterator[_Point]:
    problem = next(p for p, k in PROBLEMS.items() if k == kind)
    _, res = cached_plan(
        ctx.model,
        f"{kind}_none",
        PlannerOptions(N=ctx.grid),
        use_cache=False,
        progress=ctx.progress,
    )
    assert res is not None
    for shaper in ("zv", "zvd", "ei"):
        yield _Point(
            problem,
            "shaped",
            f"{shaper} after planning",
            shape_plan(ctx.model, res, mode_shaper(ctx.model, shaper)),
        )


def _elastic_ddq(ctx: Context, kind: str, bounds: tuple[float | None, ...]) -> Iterator[_Point]:
    problem = next(p for p, k in PROBLEMS.items() if k == kind)
    for dd in bounds:
        if dd is None:
            continue  # the paper's plan: the elastic family's x1 point
        opts = PlannerOptions(N=ctx.grid, limits={"ddQ_A": dd})
        traj, _ = _plan(ctx, f"{kind}_elastic", opts, f"{kind}-ddq-{dd}")
        yield _Point(problem, "elastic_ddQ", f"d2Q_A <= {dd:.3g}", traj)


def _elastic_shaped(
    ctx: Context, kind: str, shapers: tuple[str, ...], bounds: tuple[float | None, ...]
) -> Iterator[_Point]:
    problem = next(p for p, k in PROBLEMS.items() if k == kind)
    for shaper in shapers:
        for dd in bounds:
            limits = {} if dd is None else {"ddQ_A": dd}
            opts = PlannerOptions(N=ctx.grid, limits=limits, shaper=mode_shaper(ctx.model, shaper))
            label = f"{shaper}, d2Q_A <= {dd:.3g}" if dd else shaper
            traj, _ = _plan(ctx, f"{kind}_elastic", opts, f"{kind}-{shaper}-{dd}")
            yield _Point(problem, "elastic_shaped", label, traj)


def _mode_aware(ctx: Context, kind: str) -> Iterator[_Point]:
    """The mode-aware plan: the rule's shaper and d2Q_A bound (flexsim.mode_aware)."""
    problem = next(p for p, k in PROBLEMS.items() if k == kind)
    rule = ModeAwareRule()
    opts = mode_aware_options(ctx.model, kind, PlannerOptions(N=ctx.grid), rule)
    label = f"SI +-{100 * rule.band:g} %, d2Q_A ramp {rule.ramp_periods:g} period (mode-aware)"
    traj, _ = _plan(ctx, f"{kind}_elastic", opts, f"{kind}-mode-aware")
    yield _Point(problem, "elastic_shaped", label, traj)


def _polynomial(ctx: Context, factors: tuple[float, ...]) -> Iterator[_Point]:
    names = list(PAPER_BOUNDS)
    T = minimal_polynomial_duration(
        ctx.model,
        lambda T: PathPolynomial(ctx.path, T).flat_output(np.linspace(0, T, 801)),
        names,
        plan_limits(ctx.model, PlannerOptions()),
        rtol=1e-10,  # a point of the front, not a solver's starting guess
    )
    for f in factors:
        yield _Point(
            "path",
            "polynomial",
            f"degree 9, {f:g} x shortest ({T * f:.3f} s)",
            polynomial_trajectory(ctx.model, ctx.path, T * f),
        )


def _jerk_limited(ctx: Context, fractions: tuple[float, ...]) -> Iterator[_Point]:
    kin = ctx.model.kinematics
    q0, q1 = kin.ik(ctx.params.path.start), kin.ik(ctx.params.path.end)
    fast = ctx.trajectory("ptptom_none")
    acc = np.max(np.abs(fast.ddq_A), axis=0)  # what the time-optimal plan's torques allow
    for f in fractions:
        yield _Point(
            "ptp",
            "jerk_limited",
            f"Ruckig, acceleration {f:g} x the plan's",
            ruckig_trajectory(ctx.model, q0, q1, acc * f),
        )


def _toppra(ctx: Context) -> Iterator[_Point]:
    kin = ctx.model.kinematics
    q0, q1 = kin.ik(ctx.params.path.start), kin.ik(ctx.params.path.end)
    for elastic in (True, False):
        tag = "with |Q_A|" if elastic else "without |Q_A|"
        on_path = plan_toppra(ctx.model, ctx.path, elastic_limits=elastic)
        yield _Point("path", "toppra", f"TOPP-RA {tag}", toppra_trajectory(ctx.model, on_path))
        joint = plan_toppra_joint(ctx.model, q0, q1, elastic_limits=elastic)
        yield _Point(
            "ptp", "toppra", f"TOPP-RA {tag}, joint line", toppra_trajectory(ctx.model, joint)
        )


def _candidates(ctx: Context) -> list[Callable[[], Iterator[_Point]]]:
    q = ctx.quick
    scales: tuple[float, ...] = tuple(sorted({*ELASTIC_SCALES[::2], 1.0})) if q else ELASTIC_SCALES
    shapers = ("zvd", "ei") if q else ("zv", "zvd", "ei")
    bounds = (None, 2.5e4) if q else DDQ_BOUNDS
    out: list[Callable[[], Iterator[_Point]]] = []
    for kind in ("pctom", "ptptom"):
        out += [
            lambda kind=kind: _elastic(ctx, kind, scales),  # type: ignore[misc]
            lambda kind=kind: _elastic_ddq(ctx, kind, bounds),  # type: ignore[misc]
            lambda kind=kind: _shaped(ctx, kind),  # type: ignore[misc]
            lambda kind=kind: _elastic_shaped(ctx, kind, shapers, bounds),  # type: ignore[misc]
            lambda kind=kind: _mode_aware(ctx, kind),  # type: ignore[misc]
        ]
    out += [
        lambda: _polynomial(ctx, (1.0, 1.5) if q else (1.0, 1.2, 1.5, 2.0)),
        lambda: _jerk_limited(ctx, (1.0, 0.5) if q else (1.0, 0.6, 0.35)),
        lambda: _toppra(ctx),
    ]
    return out


def _run_point(ctx: Context, folder: Any, p: _Point) -> dict[str, Any]:
    run = ctx.run("mjcf", "ac", p.trajectory)
    name = _slug(f"{p.problem}-{p.family}-{p.label}")
    rel = f"runs/{name}.npz"
    run.save(folder / rel)
    m = case_metrics(run, ctx.params)
    return {
        "problem": p.problem,
        "family": p.family,
        "label": p.label,
        "t_e": p.trajectory.duration,
        "residual_vibration": m.residual_vibration,
        "residual_low": m.residual_low,
        "residual_high": m.residual_high,
        "residual_axis_share": m.residual_axis_share,
        "stop_error": m.stop_error,
        "rms_tcp_acc_error": m.rms_tcp_acc_error,
        "max_sigma_b_ratio": m.max_sigma_b_ratio,
        "max_sigma_b_combined_ratio": m.max_sigma_b_combined_ratio,
        "max_abs_dQ_A": float(max(m.max_abs_dQ_A)),
        "max_abs_dQ_A_per_axis": m.max_abs_dQ_A,
        "bound_excess_pct": _excess(ctx, p.trajectory),
        "mode_aware": "(mode-aware)" in p.label,
        "run": rel,
    }


def fastest(points: list[dict[str, Any]], problem: str, level: float) -> dict[str, dict[str, Any]]:
    """Per family, the fastest point of ``problem`` with residual vibration <= ``level``."""
    out: dict[str, dict[str, Any]] = {}
    for p in points:
        if p["problem"] != problem or p["residual_vibration"] > level:
            continue
        best = out.get(p["family"])
        if best is None or p["t_e"] < best["t_e"]:
            out[p["family"]] = p
    return out


def answers(points: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary's answers: per problem and residual level, the fastest point of each family,
    the fastest family overall and among the references that keep the paper's bounds, and the
    time the elastic bounds cost against shaping."""
    out: dict[str, Any] = {}
    for problem in PROBLEMS:
        per: dict[str, Any] = {}
        for level in LEVELS:
            best = fastest(points, problem, level)
            # each family's fastest point that keeps the bounds, which need not be its fastest
            keeping = fastest(
                [p for p in points if p["bound_excess_pct"] <= BOUND_KEPT_PCT], problem, level
            )
            keys = ("label", "t_e", "residual_vibration", "bound_excess_pct")
            entry: dict[str, Any] = {
                "fastest_per_family": {f: {k: p[k] for k in keys} for f, p in best.items()},
                "fastest_family": min(best, key=lambda f: best[f]["t_e"]) if best else None,
                "fastest_family_within_bounds": (
                    min(keeping, key=lambda f: keeping[f]["t_e"]) if keeping else None
                ),
                "fastest_within_bounds": (
                    {k: min(keeping.values(), key=lambda p: p["t_e"])[k] for k in keys}
                    if keeping
                    else None
                ),
            }
            e = best.get("elastic")
            scan = [p for p in points if p["problem"] == problem and p["family"] == "elastic"]
            if scan:
                low = min(scan, key=lambda p: p["residual_vibration"])
                entry["elastic_least_vibration"] = {k: low[k] for k in keys}
            sh = [best[f] for f in ("shaped", "elastic_shaped") if f in best]
            if e is not None and sh:
                s = min(sh, key=lambda p: p["t_e"])
                entry["elastic_vs_shaping"] = {
                    "elastic": e["label"],
                    "shaping": f"{s['family']}: {s['label']}",
                    "extra_time_pct": 100.0 * (e["t_e"] / s["t_e"] - 1.0),
                }
            per[str(level)] = entry
        out[problem] = per
    return out


def pareto_front(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The points no other point beats in both motion time and residual vibration, by t_e."""
    front: list[dict[str, Any]] = []
    for p in sorted(points, key=lambda p: (p["t_e"], p["residual_vibration"])):
        if not front or p["residual_vibration"] < front[-1]["residual_vibration"]:
            front.append(p)
    return front


def _figure(points: list[dict[str, Any]], quick: bool, grid: int) -> Any:
    markers = dict(zip(FAMILIES, ("o", "P", "s", "D", "^", "v", "x"), strict=True))
    colors = dict(zip(FAMILIES, (f"C{i}" for i in range(len(FAMILIES))), strict=True))
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    for ax, (problem, kind) in zip(axes, PROBLEMS.items(), strict=True):
        first = ax is axes[0]
        for fam in FAMILIES:
            pts = [p for p in points if p["problem"] == problem and p["family"] == fam]
            for keeps in (True, False):
                sel = [p for p in pts if (p["bound_excess_pct"] <= BOUND_KEPT_PCT) == keeps]
                # filled: within the paper's bounds; hollow (faint for "x"): beyond them
                style = (
                    {"color": colors[fam]}
                    if keeps or markers[fam] == "x"
                    else {"facecolors": "none", "edgecolors": colors[fam]}
                )
                ax.scatter(
                    [p["t_e"] for p in sel],
                    [p["residual_vibration"] for p in sel],
                    marker=markers[fam],
                    s=36,
                    alpha=1.0 if keeps else 0.6,
                    **style,
                    label=fam.replace("_", " ") if first and keeps else None,
                )
        front = pareto_front(
            [
                p
                for p in points
                if p["problem"] == problem and p["bound_excess_pct"] <= BOUND_KEPT_PCT
            ]
        )
        ax.step(
            [p["t_e"] for p in front],
            [p["residual_vibration"] for p in front],
            "k-",
            where="post",
            lw=0.8,
            alpha=0.7,
            label="Pareto front within the bounds" if first else None,
        )
        for p in points:
            if p["problem"] != problem:
                continue
            # the notes point at their markers from beside them, not over them
            if p["mode_aware"]:
                ax.annotate(
                    "mode-aware",
                    (p["t_e"], p["residual_vibration"]),
                    fontsize=8,
                    xytext=(14, -16),
                    textcoords="offset points",
                    arrowprops={"arrowstyle": "-", "lw": 0.5},
                )
            if p["family"] == "elastic" and p["label"].endswith("x1"):
                ax.annotate(
                    "paper's bounds",
                    (p["t_e"], p["residual_vibration"]),
                    fontsize=8,
                    xytext=(14, 10),
                    textcoords="offset points",
                    arrowprops={"arrowstyle": "-", "lw": 0.5},
                )
        ax.axhline(
            0.3,
            color="0.5",
            ls=":",
            lw=0.8,
            label="0.3 m/s$^2$ (vibration-free)" if first else None,
        )
        ax.set_yscale("log")
        ax.set_xlabel("motion time $t_e$ [s]")
        where = "along the path" if problem == "path" else "point to point"
        ax.set_title(f"{kind.upper()} ({where})")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("residual vibration [m/s$^2$]")
    fig.legend(loc="lower center", ncol=5, fontsize=8, frameon=False)
    note = f"quick run, N = {grid}" if quick else f"N = {grid}"
    fig.suptitle(
        f"Fig. 18: motion time against residual vibration (peak |a2 - a2,des| in the "
        f"0.5 s after the motion), AC on the MJCF robot ({note})\nfilled: within the "
        "paper's bounds, hollow: beyond them",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig


def _cell(text: str) -> str:
    """``text`` for a markdown table cell: a ``|`` (as in ``|Q_A|``) would end the cell."""
    return text.replace("|", "\\|")


def _markdown(summary: dict[str, Any]) -> str:
    pts = summary["points"]
    lines = [
        "# flexsim pareto: motion time against residual vibration",
        "",
        f"{'Quick run. ' if summary['quick'] else ''}Plans on N = {summary['grid']}; every "
        f"point is one closed-loop run (AC on the MJCF robot); {len(pts)} points, "
        f"{summary['wall_s']:.0f} s. Residual vibration: peak |a2 - a2,des| in the first "
        "0.5 s after the motion. Bound excess: the reference's own worst excess over the "
        "paper's bounds (elastic ones included), % of the bound.",
        "",
    ]
    for problem, kind in PROBLEMS.items():
        lines += [
            f"## {kind.upper()} ({problem})",
            "",
            "| family | label | t_e [s] | residual [m/s^2] | RMS error [m/s^2] | "
            "sigma_b ratio (eq. 34 / corner) | max abs dQ_A [N m/s] | bound excess [%] |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for p in sorted((p for p in pts if p["problem"] == problem), key=lambda p: p["t_e"]):
            lines.append(
                f"| {p['family']} | {_cell(p['label'])} | {p['t_e']:.4f} | "
                f"{p['residual_vibration']:.3f} | {p['rms_tcp_acc_error']:.3f} | "
                f"{p['max_sigma_b_ratio']:.2f} / {p['max_sigma_b_combined_ratio']:.2f} | "
                f"{p['max_abs_dQ_A']:.0f} | {p['bound_excess_pct']:+.1f} |"
            )
        lines += ["", "At equal residual vibration:", ""]
        for level, a in summary["answers"][problem].items():
            if not a["fastest_per_family"]:
                lines.append(f"- <= {level} m/s^2: no point gets there.")
                continue
            ranked = sorted(a["fastest_per_family"].items(), key=lambda kv: kv[1]["t_e"])
            fams = ", ".join(f"{f} {v['t_e']:.4f} s" for f, v in ranked)
            w = a.get("fastest_within_bounds")
            within = (
                f"{a['fastest_family_within_bounds']} ({w['label']}, {w['t_e']:.4f} s)"
                if w
                else "none"
            )
            text = (
                f"- <= {level} m/s^2: fastest {a['fastest_family']}; within the paper's "
                f"bounds {within} (fastest per family: {fams})"
            )
            if "elastic_vs_shaping" not in a and "elastic_least_vibration" in a:
                low = a["elastic_least_vibration"]
                text += (
                    f"; the elastic bounds alone do not get there (least "
                    f"{low['residual_vibration']:.3f} m/s^2, {low['label']}, "
                    f"{low['t_e']:.4f} s)"
                )
            if "elastic_vs_shaping" in a:
                c = a["elastic_vs_shaping"]
                text += (
                    f"; the elastic bounds alone ({c['elastic']}) take "
                    f"{c['extra_time_pct']:+.1f} % against {c['shaping']}"
                )
            lines.append(text + ".")
        lines.append("")
    return "\n".join(lines) + "\n"


def pareto(ctx: Context) -> dict[str, Any]:
    """Plan, run and measure every point (module doc); write ``<ctx.out>/pareto/``.

    Raises:
        OSError: a file could not be written (a full disk), naming it; what this run had
            written in the folder is removed, and the folder's summary with it."""
    folder = ctx.folder("pareto")
    summary = (folder / "summary.json", folder / "summary.md")
    with undone_on_write_failure(folder, also=summary, say=ctx.say):
        return _pareto(ctx, folder)


def _pareto(ctx: Context, folder: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    for f in clean_stale(folder):
        ctx.say(f"removed {f}, left by a run that was killed")
    (folder / "runs").mkdir(exist_ok=True)
    points: list[dict[str, Any]] = []
    families = _candidates(ctx)
    with steps(ctx.progress, "pareto families", len(families)) as done:
        for make in families:
            last = "no points"
            for p in make():
                ctx.say(f"[pareto {len(points) + 1}] {p.problem} {p.family}: {p.label}")
                points.append(_run_point(ctx, folder, p))
                last = f"{p.problem} {p.family}"
            done(f"{last}, {len(points)} points so far")
    summary: dict[str, Any] = {
        "quick": ctx.quick,
        "grid": ctx.grid,
        "families": list(FAMILIES),
        "levels_m_s2": list(LEVELS),
        "points": points,
        "answers": answers(points),
        "wall_s": time.perf_counter() - t0,
    }
    save_figure(_figure(points, ctx.quick, ctx.grid), folder / "fig18_pareto.png", pdf=True)
    ctx.write_summary(folder, summary)
    atomic_write_text(folder / "summary.md", _markdown(summary))
    ctx.say(f"wrote {folder / 'summary.md'} ({summary['wall_s']:.0f} s, {len(points)} points)")
    out: dict[str, Any] = json.loads(json.dumps(summary, default=str))
    return out
