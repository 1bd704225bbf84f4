"""The paper's experiments in the twin (Sec. VI-C, VI-D): ``python -m experiments``.

generalization (rolling-prediction RMSE, Fig. 'generalization'), tracking (figure-8, Table I),
transport (the four legs), ablations; results in ``reports/metrics.json`` and ``reports/REPORT.md``.
"""

from .config import CONDITIONS, EvalConfig, reduced_config

__all__ = ["CONDITIONS", "EvalConfig", "reduced_config", "run_evaluation"]


def __getattr__(name: str):
    if name == "run_evaluation":  # lazy: the runner loads torch, MuJoCo and CasADi (seconds)
        import importlib

        return importlib.import_module("experiments.runner").run_evaluation
    raise AttributeError(name)
