"""Trajectory planners: the time-optimal PCTOM (eq. 29) and PTPTOM (eq. 31) with CasADi + IPOPT,
with or without the elastic bounds and an input shaper planned in, the paper's four cases with a
plan cache, polynomial references, post-hoc shaping, and the TOPP-RA and Ruckig baselines.

How a plan is made: :mod:`~flexsim.planners.problem` (what a problem is),
:mod:`~flexsim.planners.problems` (the two chains), :mod:`~flexsim.planners.points` (a grid
point's compiled rows), :mod:`~flexsim.planners.transcription` and :mod:`~flexsim.planners.nlp`
(the NLP), :mod:`~flexsim.planners.solve` and :mod:`~flexsim.planners.stages` (IPOPT, warm
starts, refinement, shaping), :mod:`~flexsim.planners.results` (the plan, re-checked).
"""

from flexsim.infra.exports import lazy_exports

_EXPORTS = {
    "PlannerOptions": "problem",
    "PlanningError": "problem",
    "InfeasibleProblemError": "problem",
    "SolveStatus": "problem",
    "PlanResult": "results",
    "PlanMeta": "plan_meta",
    "SolveInfo": "solveinfo",
    "plan_pctom": "pctom",
    "plan_ptptom": "ptptom",
    "CASES": "cases",
    "PAPER": "cases",
    "Case": "cases",
    "plan_case": "cases",
    "cached_case_trajectory": "cases",
    "polynomial_trajectory": "polynomial",
    "shape_plan": "posthoc",
    "plan_toppra": "toppra_baseline",
    "ruckig_trajectory": "ruckig_baseline",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
