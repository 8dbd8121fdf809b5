"""Statistics of a grid's stored results: per run, AUC (LEARN's) and the final policy's
successes; per task and over all tasks, means with 95% stratified-bootstrap confidence
intervals (scipy.stats.bootstrap over the runs of each task independently, percentile
intervals, as rliable's stratified bootstrap); relative improvement over ExtOnly ("none").
Nothing here runs a model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from extlearn.errors import ExtlearnError
from extlearn.rl.metrics import cumulative_successes
from extlearn.rl.train import read_episodes

METRICS = ("auc", "final_successes")
KIND_ORDER = ("none", "learn", "ext-learn")
REPS = 2000


def load_runs(grid_dir: str | Path) -> tuple[dict, list[dict]]:
    """The grid's spec and its finished runs (identity, result, folder)."""
    grid_dir = Path(grid_dir)
    meta = grid_dir / "grid.json"
    if not meta.is_file():
        raise ExtlearnError(f"{grid_dir}: not a grid folder (no grid.json; run `extlearn experiments run` first)")
    spec = json.loads(meta.read_text())["spec"]
    runs = []
    for res in sorted((grid_dir / "runs").glob("*/result.json")):
        r = json.loads(res.read_text())
        runs.append({**r["identity"], "auc": r["auc"], "final_successes": r["final_successes"], "steps_done": r["steps"],
                     "folder": res.parent})
    return spec, runs


def _interval(samples: list[np.ndarray], seed: int = 0) -> dict:
    """Mean over tasks of per-task means, with a 95% CI resampling runs within each task."""
    from scipy.stats import bootstrap

    samples = [np.asarray(s, dtype=np.float64) for s in samples if len(s)]
    mean = float(np.mean([s.mean() for s in samples]))
    if all(len(s) < 2 for s in samples) or all(np.ptp(s) == 0 for s in samples):
        return {"mean": mean, "ci": [mean, mean]}

    def stat(*xs, axis=-1):
        return np.mean([x.mean(axis=axis) for x in xs], axis=0)

    res = bootstrap(samples, stat, n_resamples=REPS, confidence_level=0.95, method="percentile",
                    vectorized=True, random_state=np.random.default_rng(seed))
    return {"mean": mean, "ci": [float(res.confidence_interval.low), float(res.confidence_interval.high)]}


def _kinds(runs) -> list[str]:
    present = {r["reward"] for r in runs}
    return [k for k in KIND_ORDER if k in present]


def summarize(grid_dir: str | Path) -> dict:
    """{"overall": {kind: {metric: {"mean", "ci"}}}, "per_task": {"4": {kind: ...}}, ...}."""
    spec, runs = load_runs(grid_dir)
    if not runs:
        raise ExtlearnError(f"{grid_dir}: no finished runs yet")
    tasks = sorted({r["task"] for r in runs})
    out = {"overall": {}, "per_task": {str(t): {} for t in tasks}, "improvement_over_none": {}, "runs": {},
           "runs_per_task": {}}
    for kind in _kinds(runs):
        mine = [r for r in runs if r["reward"] == kind and r["final_successes"] is not None]
        out["runs"][kind] = len(mine)
        by_task = {t: {m: [r[m] for r in mine if r["task"] == t] for m in METRICS} for t in tasks}
        out["runs_per_task"][kind] = min(len(by_task[t]["auc"]) for t in tasks)  # 1: no interval to speak of
        out["overall"][kind] = {m: _interval([by_task[t][m] for t in tasks]) for m in METRICS}
        for t in tasks:
            if by_task[t]["auc"]:
                out["per_task"][str(t)][kind] = {m: _interval([by_task[t][m]]) for m in METRICS}
    base = out["overall"].get("none")
    for kind, v in out["overall"].items():
        if kind != "none" and base:
            out["improvement_over_none"][kind] = {
                m: (v[m]["mean"] - base[m]["mean"]) / base[m]["mean"] if base[m]["mean"] else None for m in METRICS}
    out["expected_runs"] = _expected(spec)
    return out


def _expected(spec: dict) -> int:
    per_lang = len(spec["instructions"]) * len(spec["seeds"])
    return len(spec["tasks"]) * sum(len(spec["seeds"]) if k == "none" else per_lang for k in spec["rewards"])


def curves(grid_dir: str | Path, points: int = 50):
    """Cumulative successful episodes on a common step grid: {kind: {task: (runs, points)}}."""
    spec, runs = load_runs(grid_dir)
    grid = np.linspace(0, spec["steps"], points + 1)
    out: dict = {}
    for r in runs:
        eps = read_episodes(Path(r["folder"]) / "episodes.jsonl")
        c = cumulative_successes([e["step"] for e in eps], [e["success"] for e in eps], grid)
        out.setdefault(r["reward"], {}).setdefault(r["task"], []).append(c)
    return grid, {k: {t: np.array(v) for t, v in sorted(out[k].items())} for k in KIND_ORDER if k in out}


def band(per_task: dict[int, np.ndarray], seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over tasks (of per-task mean over runs) at every step point, with 95% bands."""
    n = next(iter(per_task.values())).shape[1]
    mean, lo, hi = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        iv = _interval([v[:, j] for v in per_task.values()], seed)
        mean[j], (lo[j], hi[j]) = iv["mean"], iv["ci"]
    return mean, lo, hi
