"""Types of the lazy exports of :mod:`flexsim.planners` (tests/test_stubs.py)."""

from flexsim.planners.cases import CASES as CASES
from flexsim.planners.cases import PAPER as PAPER
from flexsim.planners.cases import Case as Case
from flexsim.planners.cases import cached_case_trajectory as cached_case_trajectory
from flexsim.planners.cases import plan_case as plan_case
from flexsim.planners.pctom import plan_pctom as plan_pctom
from flexsim.planners.plan_meta import PlanMeta as PlanMeta
from flexsim.planners.polynomial import polynomial_trajectory as polynomial_trajectory
from flexsim.planners.posthoc import shape_plan as shape_plan
from flexsim.planners.problem import InfeasibleProblemError as InfeasibleProblemError
from flexsim.planners.problem import PlannerOptions as PlannerOptions
from flexsim.planners.problem import PlanningError as PlanningError
from flexsim.planners.problem import SolveStatus as SolveStatus
from flexsim.planners.ptptom import plan_ptptom as plan_ptptom
from flexsim.planners.results import PlanResult as PlanResult
from flexsim.planners.ruckig_baseline import ruckig_trajectory as ruckig_trajectory
from flexsim.planners.solveinfo import SolveInfo as SolveInfo
from flexsim.planners.toppra_baseline import plan_toppra as plan_toppra

__all__: list[str]
