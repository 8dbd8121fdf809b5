"""Learning-curve metrics of a run's episode records."""

from __future__ import annotations

import numpy as np


def cumulative_successes(end_steps, successes, grid) -> np.ndarray:
    """Successful episodes finished by each step of ``grid``."""
    order = np.argsort(np.asarray(end_steps), kind="stable")
    steps = np.asarray(end_steps, dtype=np.float64)[order]
    cum = np.cumsum(np.asarray(successes, dtype=np.float64)[order])
    idx = np.searchsorted(steps, np.asarray(grid, dtype=np.float64), side="right")
    if len(cum) == 0:
        return np.zeros(len(idx))
    return np.where(idx > 0, cum[np.maximum(idx - 1, 0)], 0.0)


def auc(end_steps, successes, budget: int) -> float:
    """Area under cumulative successful episodes vs. timesteps over [0, budget], divided by
    the budget: LEARN's measure (rl-learn's compute_areas.py), here exact for the step
    function rather than trapezoids between log points. Episodes ending after ``budget``
    are ignored. A run with its first success at step s and none after scores 1 - s/budget."""
    if budget <= 0:
        raise ValueError("budget must be positive")
    steps = np.asarray(end_steps, dtype=np.float64)
    ok = np.asarray(successes, dtype=bool)
    keep = ok & (steps <= budget)
    return float(np.sum(budget - steps[keep]) / budget)
