"""The Pareto summary's answers on points with known numbers (the runs are the CI smoke run's)."""

from __future__ import annotations

from typing import Any

from flexsim.experiments.pareto import answers, fastest, pareto_front


def _p(
    family: str, t_e: float, rv: float, excess: float = 0.0, problem: str = "ptp", label: str = ""
) -> dict[str, Any]:
    return {
        "problem": problem,
        "family": family,
        "label": label or f"{family} {t_e}",
        "t_e": t_e,
        "residual_vibration": rv,
        "bound_excess_pct": excess,
    }


POINTS = [
    _p("elastic", 0.62, 4.7, label="Q_A,dQ_A x1"),
    _p("elastic", 0.76, 1.1, label="Q_A,dQ_A x0.7"),
    _p("shaped", 0.56, 1.4, excess=450.0),
    _p("elastic_shaped", 0.69, 0.13),
    _p("elastic_shaped", 0.66, 0.7),
    _p("toppra", 0.43, 68.0, excess=8e4),
    _p("polynomial", 1.08, 0.06, problem="path"),
]


def test_fastest_per_family_at_a_level() -> None:
    best = fastest(POINTS, "ptp", 1.0)
    assert set(best) == {"elastic_shaped"}
    assert best["elastic_shaped"]["t_e"] == 0.66
    assert fastest(POINTS, "ptp", 0.05) == {}


def test_answers() -> None:
    a = answers(POINTS)["ptp"]
    # at 3 m/s^2 the post-hoc shaped plan is fastest, but only the planned shaper keeps the bounds
    at3 = a["3.0"]
    assert at3["fastest_family"] == "shaped"
    assert at3["fastest_family_within_bounds"] == "elastic_shaped"
    c = at3["elastic_vs_shaping"]
    assert c["elastic"] == "Q_A,dQ_A x0.7" and c["extra_time_pct"] == 100 * (0.76 / 0.56 - 1)
    # at 1 m/s^2 the elastic bounds alone do not get there: their least vibration is named
    at1 = a["1.0"]
    assert "elastic_vs_shaping" not in at1
    assert at1["elastic_least_vibration"]["residual_vibration"] == 1.1
    assert a["0.3"]["fastest_family"] == "elastic_shaped"
    assert answers(POINTS)["path"]["0.3"]["fastest_family"] == "polynomial"


def test_within_the_bounds_is_each_familys_fastest_point_that_keeps_them() -> None:
    """A family whose fastest point breaks the bounds may still have a slower one that keeps
    them and beats every other family: that point is the answer, named with its label."""
    points = [*POINTS, _p("elastic", 0.64, 2.9, label="|Q_A|,|dQ_A| x0.9")]
    at3 = answers(points)["ptp"]["3.0"]
    assert at3["fastest_family_within_bounds"] == "elastic"
    assert at3["fastest_within_bounds"]["label"] == "|Q_A|,|dQ_A| x0.9"
    points.append(_p("shaped", 0.60, 2.0, excess=0.3, label="shaped, bounds kept"))
    at3 = answers(points)["ptp"]["3.0"]
    # shaped's fastest (0.56 s) breaks the bounds by 450 %; its 0.60 s point keeps them and
    # beats elastic's 0.64 s
    assert at3["fastest_per_family"]["shaped"]["t_e"] == 0.56
    assert at3["fastest_family_within_bounds"] == "shaped"
    assert at3["fastest_within_bounds"]["t_e"] == 0.60


def test_a_label_with_bars_stays_in_its_table_cell() -> None:
    from flexsim.experiments.pareto import _cell

    assert _cell("|Q_A| x1") == "\\|Q_A\\| x1"


def test_the_pareto_front_keeps_the_points_nothing_beats_in_both() -> None:
    pts = [
        {"t_e": t, "residual_vibration": r, "id": i}
        for i, (t, r) in enumerate(
            [(0.5, 3.0), (0.6, 1.0), (0.55, 4.0), (0.7, 1.0), (0.8, 0.2), (0.65, 0.9)]
        )
    ]
    front = pareto_front(pts)
    assert [p["id"] for p in front] == [0, 1, 5, 4]
    for p in pts:  # every point off the front is beaten in both by one on it
        if p not in front:
            assert any(
                q["t_e"] <= p["t_e"] and q["residual_vibration"] <= p["residual_vibration"]
                for q in front
            )
