"""Experiments: one module per paper figure (5-17), the mode-aware plans and their figures,
``reproduce``, the Pareto front (fig. 18) and the model-mismatch study."""

from flexsim.infra.exports import lazy_exports

_EXPORTS = {
    "Context": "common",
    "run_experiment": "registry",
    "EXPERIMENTS": "registry",
    "StudyConfig": "mismatch",
    "run_study": "mismatch",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
