"""Statistics of a grid's stored results: per run, AUC (LEARN's) and the final policy's
successes; per task and over all tasks, means with 95% confidence intervals; and, for each
language reward kind, its change against ExtOnly ("none") paired by task and seed, with an
interval. Nothing here runs a model.

Intervals. The overall figure is the mean over tasks of each task's mean over its runs. Its
standard error adds the tasks' variances of the mean (s_t^2 / n_t); the interval is Student's t
with Welch-Satterthwaite degrees of freedom. A task with a single run borrows the pooled
within-task variance of the tasks that have several (with their degrees of freedom); with one
run per task everywhere there is no interval (``ci`` is null). A paired ratio A/B (a kind's
mean over ExtOnly's on the same task and seed) gets Fieller's interval from the same
variances of z = a - R b per pair (:func:`ratio_interval`); the delta method's symmetric
interval used before went below 0 at a few pairs. The percentile bootstrap used before that
covered about 75% at two runs per task; these cover 93-97% in simulation
(``tests/test_stats.py``) at 2 to 10 runs per task. Beside the ratio, each pair of kinds gets
rliable's interquartile mean of ExtOnly-normalised scores and probability of improvement
(:func:`robust_comparison`), which one lucky run moves less than a mean; their bootstrap holds
the base kind's normalising means fixed, so the IQM's interval leaves out their uncertainty.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_record, read_json
from extlearn.experiments.forks import fork_cells, fork_row, fork_summary
from extlearn.kinds import KINDS, REWARD_KINDS
from extlearn.rl.metrics import cumulative_successes
from extlearn.rl.records import RUN_NAME, finished_episodes, is_finished, packed_names, read_result

METRICS = ("auc", "final_successes")


def read_grid_record(path: Path) -> dict:
    """grid.json: the spec and its hash, as the runner wrote them."""
    record = check_record(read_json(path, "a grid's record"), path, digest="str", spec="dict")
    check_record(record["spec"], f"{path}: spec", name="str", tasks="list", rewards="list", seeds="list", steps="int")
    return record


# A pack's runs that are another committed pack's (the same ids and bytes), kept there once:
# {"runs": {"<run id>": "<that pack's folder, relative to this one>"}} (`experiments pack --share`), a
# folder inside the results tree or beside this pack (checked when read: ``_shared_inside``).
SHARED = "shared.json"


def run_folders(grid_dir: str | Path) -> dict[str, Path]:
    """Every finished run of a grid folder or pack by id: its folder ``runs/<id>`` (a packed run
    is read through that path too: ``extlearn.rl.records.PACK_ARCHIVE``), and the runs it shares
    with another pack (``shared.json``), each checked to be there."""
    grid_dir = Path(grid_dir)
    runs = grid_dir / "runs"
    out = {p.parent.name: p.parent for p in runs.glob("*/result.json")}
    for name in packed_names(grid_dir):
        out.setdefault(name, runs / name)
    shared = grid_dir / SHARED
    if shared.exists() or shared.is_symlink():  # a link to /dev/zero, a FIFO, a folder: refused, never skipped
        for rid, where in check_record(read_json(shared, "a pack's shared runs"), shared, runs="dict")["runs"].items():
            if not RUN_NAME.fullmatch(rid):
                raise ExtlearnError(f"{shared}: run {rid!r:.80}: expected a run id")
            if not isinstance(where, str) or not where or "\0" in where or Path(where).is_absolute():
                raise ExtlearnError(f"{shared}: run {rid}: {where!r:.80}: expected a pack's path relative to this one")
            folder = grid_dir / where / "runs" / rid
            if not _shared_inside(grid_dir, where):
                raise ExtlearnError(f"{shared}: run {rid}: {where!r:.80} leads out of the results tree (expected a "
                                    "pack under results/ or beside this one, so the pack can be moved)")
            if not is_finished(folder):
                raise ExtlearnError(f"{shared}: run {rid}: no finished run at {folder} (expected a pack's path "
                                    "relative to this one)")
            out.setdefault(rid, folder)
    return dict(sorted(out.items()))


def _shared_inside(grid_dir: Path, where: str) -> bool:
    """``where`` (relative to the pack ``grid_dir``) is inside a results/ folder above the pack, or
    this checkout's results/, or beside the pack (under its parent): the committed packs' paths
    ("../../verify-100k", "../oracle") are; one climbing with ../../../.. out of them is not."""
    try:
        here = grid_dir.resolve()
        target = (here / where).resolve()
    except (OSError, RuntimeError):  # a link loop: leads nowhere
        return False
    roots = [here.parent, *(a for a in here.parents if a.name == "results"), _RESULTS.resolve()]
    return any(root in target.parents for root in roots)


_RESULTS = Path(__file__).resolve().parents[2] / "results"  # this checkout's committed packs


def load_runs(grid_dir: str | Path) -> tuple[dict, list[dict]]:
    """The grid's spec and its finished runs (identity, result, folder)."""
    grid_dir = Path(grid_dir)
    meta = grid_dir / "grid.json"
    if not meta.is_file():
        raise ExtlearnError(f"{grid_dir}: not a grid folder (no grid.json; run `extlearn experiments run` first)")
    spec = read_grid_record(meta)["spec"]
    runs = []
    for folder in run_folders(grid_dir).values():
        r = read_result(folder / "result.json")
        runs.append({**r["identity"], "auc": r["auc"], "final_successes": r["final_successes"],
                     "steps_done": r["steps"], "episodes": r["episodes"], "folder": folder})
    return spec, runs


def _spread(samples: list) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The mean over groups of group means, each group's share of that mean's variance
    (s_t^2 / n_t / T^2) and its degrees of freedom; None where no group has two runs."""
    n = np.array([len(x) for x in samples])
    mean = float(np.mean([x.mean() for x in samples]))
    multi = n >= 2
    if not multi.any():
        return None
    var = np.array([x.var(ddof=1) if len(x) > 1 else 0.0 for x in samples])
    dof = np.where(multi, n - 1, 0).astype(np.float64)
    if not multi.all():  # single runs borrow the pooled within-task variance
        pooled_dof = float((n[multi] - 1).sum())
        var[~multi] = float(((n[multi] - 1) * var[multi]).sum() / pooled_dof)
        dof[~multi] = pooled_dof
    return mean, var / n / len(samples) ** 2, dof


def _welch_t(v: np.ndarray, dof: np.ndarray, level: float) -> float:
    from scipy.stats import t as student_t

    df = v.sum() ** 2 / np.sum(v[v > 0] ** 2 / dof[v > 0])
    return float(student_t.ppf(0.5 + level / 2, df))


def mean_interval(samples: list, level: float = 0.95) -> dict:
    """{"mean", "ci"}: the mean over groups of each group's mean, with a t interval (above)."""
    samples = [np.asarray(x, dtype=np.float64) for x in samples if len(x)]
    if not samples:
        return {"mean": None, "ci": None}
    spread = _spread(samples)
    if spread is None:
        return {"mean": float(np.mean([x.mean() for x in samples])), "ci": None}
    mean, v, dof = spread
    se = float(np.sqrt(v.sum()))
    if se == 0.0:
        return {"mean": mean, "ci": [mean, mean]}
    half = _welch_t(v, dof, level) * se
    return {"mean": mean, "ci": [mean - half, mean + half]}


def ratio_interval(a: list, b: list, level: float = 0.95) -> dict:
    """{"ratio", "ci", "unbounded"} of mean(a)/mean(b) (means over groups of group means) for paired
    samples: a[g][i] and b[g][i] come from the same task and seed.

    Fieller's interval: every R with |mean(a - R b)| <= t * se(a - R b), the variance taken
    per task as above (pooled for single runs) and t's degrees of freedom at R = the ratio.
    Unlike the delta method's symmetric interval it is asymmetric where the ratio is, and it
    is unbounded (``ci`` null, ``unbounded`` true) where mean(b) is not told apart from 0. With
    nonnegative data (AUCs, success counts) its lower end is cut at 0."""
    a = [np.asarray(x, dtype=np.float64) for x in a]
    b = [np.asarray(x, dtype=np.float64) for x in b]
    num, den = np.mean([x.mean() for x in a]), np.mean([x.mean() for x in b])
    if den == 0:
        return {"ratio": None, "ci": None, "unbounded": False}
    r = float(num / den)

    def var_of_mean(R):  # Var(mean(a - R b)), a quadratic in R
        spread = _spread([x - R * y for x, y in zip(a, b, strict=True)])
        return None if spread is None else spread[1:]

    at_r = var_of_mean(r)
    if at_r is None:
        return {"ratio": r, "ci": None, "unbounded": False}
    if at_r[0].sum() == 0.0:
        return {"ratio": r, "ci": [r, r], "unbounded": False}
    q2 = _welch_t(*at_r, level) ** 2
    s0, s1, sm = (var_of_mean(R)[0].sum() for R in (0.0, 1.0, -1.0))
    c0, c1, c2 = s0, (s1 - sm) / 2, (s1 + sm) / 2 - s0
    # (num - R den)^2 <= q2 (c0 + c1 R + c2 R^2)  <=>  A R^2 + B R + C <= 0
    A, B, C = den**2 - q2 * c2, -2 * num * den - q2 * c1, num**2 - q2 * c0
    if A <= 0:  # the set is unbounded: the denominator's mean is within noise of 0
        return {"ratio": r, "ci": None, "unbounded": True}
    root = np.sqrt(max(B * B - 4 * A * C, 0.0))
    lo, hi = (-B - root) / (2 * A), (-B + root) / (2 * A)
    if all((x >= 0).all() for x in a + b):
        lo = max(lo, 0.0)
    return {"ratio": r, "ci": [float(lo), float(hi)], "unbounded": False}


BOOTSTRAP = 2000  # stratified bootstrap resamples (fixed seed: a report is the same every time)


def iqm(x: np.ndarray, axis: int = -1):
    """Interquartile mean: the mean of the middle 50% (rliable's; scipy's trim_mean at 0.25)."""
    from scipy.stats import trim_mean

    return trim_mean(x, 0.25, axis=axis)


def _prob_improvement(a: list[np.ndarray], b: list[np.ndarray]) -> np.ndarray:
    """P(a run of A beats a run of B on the same task), averaged over tasks; ties count half.
    Each array is (resamples, runs)."""
    per_task = [((x[:, :, None] > y[:, None, :]) + 0.5 * (x[:, :, None] == y[:, None, :])).mean((1, 2))
                for x, y in zip(a, b, strict=True)]
    return np.mean(per_task, axis=0)


def robust_comparison(a: list, b: list, level: float = 0.95, reps: int = BOOTSTRAP, seed: int = 0) -> dict:
    """rliable's aggregates (Agarwal et al., 2021) beside the ratio of means, for runs of A and
    B grouped by task: the interquartile mean of each run's score over B's mean on its task
    (tasks where B's mean is 0 are left out: nothing to normalise by), and the probability of
    improvement; each with a percentile interval from a bootstrap that resamples runs within
    each task (stratified). B's per-task normalising means are held at the data's, not resampled,
    so the IQM's interval leaves out the normaliser's uncertainty. Implemented here: rliable
    itself breaks on pandas 3."""
    a = [np.asarray(x, dtype=np.float64) for x in a]
    b = [np.asarray(x, dtype=np.float64) for x in b]
    rng = np.random.default_rng(seed)
    keep = [i for i, y in enumerate(b) if y.mean() > 0]
    scale = {i: b[i].mean() for i in keep}

    def resample(xs):  # the data itself first, then the resamples: (1 + reps, runs) per task
        return [np.vstack([x[None, :], x[rng.integers(0, len(x), (reps, len(x)))]]) for x in xs]

    ra, rb = resample(a), resample(b)
    rows = {"prob_improvement": _prob_improvement(ra, rb)}
    if keep:
        rows["iqm_normalized"] = iqm(np.hstack([ra[i] / scale[i] for i in keep]))
        rows["iqm_normalized_base"] = iqm(np.hstack([rb[i] / scale[i] for i in keep]))
    q = [50 * (1 - level), 50 * (1 + level)]
    out = {k: {"value": None, "ci": None} for k in ("iqm_normalized", "iqm_normalized_base")}
    out.update({k: {"value": float(v[0]), "ci": [float(x) for x in np.percentile(v[1:], q)]} for k, v in rows.items()})
    out["normalized_tasks"] = len(keep)
    return out


def paired(runs: list[dict], kind: str, base: str = "none") -> dict:
    """``kind`` against ``base`` on the same task and seed: ratio and difference of means,
    with intervals, for each metric. A run without a partner is left out; ``pairs`` counts the
    (task, seed) pairs (a seed's runs with several instructions are averaged first)."""
    def by_pair(name):  # a kind's runs of one task and seed (one per instruction), averaged
        rs: dict[tuple, list[dict]] = {}
        for r in runs:
            if r["reward"] == name and r["final_successes"] is not None:
                rs.setdefault((r["task"], r["seed"]), []).append(r)
        return {key: {m: float(np.mean([r[m] for r in v])) for m in METRICS} for key, v in rs.items()}

    mine, partner = by_pair(kind), by_pair(base)
    by_task: dict[int, list[tuple[dict, dict]]] = {}
    for (task, seed), a in sorted(mine.items()):
        if (task, seed) in partner:
            by_task.setdefault(task, []).append((a, partner[(task, seed)]))
    out: dict = {"pairs": sum(len(v) for v in by_task.values()), "tasks": len(by_task)}
    if not by_task:
        return out
    for m in METRICS:
        a = [[x[m] for x, _ in v] for v in by_task.values()]
        b = [[y[m] for _, y in v] for v in by_task.values()]
        ri = ratio_interval(a, b)
        ci_key = "ci" if m == "auc" else f"{m}_ci"
        out["auc_ratio" if m == "auc" else f"{m}_ratio"], out[ci_key] = ri["ratio"], ri["ci"]
        out[f"{ci_key}_unbounded"] = ri["unbounded"]
        diffs = [np.subtract(x, y) for x, y in zip(a, b, strict=True)]
        out[f"{m}_diff"] = mean_interval(diffs)
        out[f"{m}_robust"] = robust_comparison(a, b)
        flat = np.concatenate(diffs)
        out[f"{m}_pairs_ahead"] = {"ahead": int((flat > 0).sum()), "level": int((flat == 0).sum()),
                                   "behind": int((flat < 0).sum())}
        if len(by_task) > 1:  # how much the ratio rests on one task
            out[f"{m}_ratio_without_task"] = {
                str(t): ratio_interval(a[:i] + a[i + 1:], b[:i] + b[i + 1:])["ratio"] for i, t in enumerate(by_task)}
    return out


def _kinds(runs) -> list[str]:
    present = {r["reward"] for r in runs}
    return [k for k in REWARD_KINDS if k in present]


def summarize(grid_dir: str | Path) -> dict:
    """{"overall": {kind: {metric: {"mean", "ci"}}}, "per_task": {"4": {kind: ...}},
    "paired": {"<kind>_vs_<base>": {...}} for every kind against every kind before it in
    REWARD_KINDS, "first_success" (first_successes), "runs", "runs_per_task", "expected_runs"}; a
    fork grid's also "forks": successes at each goal, instructed shares and steering
    (:func:`extlearn.experiments.forks.fork_summary`)."""
    spec, runs = load_runs(grid_dir)
    if not runs:
        raise ExtlearnError(f"{grid_dir}: no finished runs yet")
    tasks = sorted({r["task"] for r in runs})
    out = {"overall": {}, "per_task": {str(t): {} for t in tasks}, "paired": {}, "runs": {}, "runs_per_task": {}}
    for kind in _kinds(runs):
        mine = [r for r in runs if r["reward"] == kind and r["final_successes"] is not None]
        out["runs"][kind] = len(mine)
        by_task = {t: {m: [r[m] for r in mine if r["task"] == t] for m in METRICS} for t in tasks}
        out["runs_per_task"][kind] = min(len(by_task[t]["auc"]) for t in tasks)  # 1: no interval to speak of
        out["overall"][kind] = {m: mean_interval([by_task[t][m] for t in tasks]) for m in METRICS}
        for t in tasks:
            if by_task[t]["auc"]:
                out["per_task"][str(t)][kind] = {m: mean_interval([by_task[t][m]]) for m in METRICS}
    kinds = _kinds(runs)
    for i, kind in enumerate(kinds):  # every kind against every kind before it (ExtOnly first)
        for base in kinds[:i]:
            out["paired"][f"{kind}_vs_{base}"] = paired(runs, kind, base)
    out["first_success"] = first_successes(runs, tasks)
    out["expected_runs"] = _expected(spec)
    if spec.get("forks"):
        out["forks"] = fork_summary([fork_row(r) for r in runs if r.get("fork")], mean_interval)
    return out


def first_successes(runs: list[dict], tasks: list[int]) -> dict:
    """Per kind and task: how many runs ever succeed in training, and the agent step of each
    one's first success (sorted; the hard tasks' measure, where most runs never succeed and an
    AUC is mostly zeros). ``share`` and ``median_step`` are over all the kind's runs.

    Every kind but ExtOnly also gets ``vs_none`` where ExtOnly ran: ``runs``, its runs with an
    ExtOnly run of the same task and seed (one per instruction, so unlike ``paired`` a seed's
    instructions are not averaged), counted by which of the two ever succeeded (``both``,
    ``this_only``, ``none_only``, ``neither``), and ``on_tasks_none_never``: its runs that
    succeed on a task where ExtOnly ran and none of ExtOnly's runs ever succeeded. Every finished
    run counts, with a final evaluation or not: the measure is training's."""
    first = {id(r): _first_success(r) for r in runs}
    out = {}
    for kind in _kinds(runs):
        per_task, firsts, n = {}, [], 0
        for t in tasks:
            mine = [r for r in runs if r["reward"] == kind and r["task"] == t]
            steps = sorted(s for r in mine if (s := first[id(r)]) is not None)
            per_task[str(t)] = {"runs": len(mine), "succeeded": len(steps), "first_steps": steps}
            firsts += steps
            n += len(mine)
        out[kind] = {"runs": n, "succeeded": len(firsts), "share": len(firsts) / n if n else None,
                     "median_step": float(np.median(firsts)) if firsts else None, "per_task": per_task}
    if "none" not in out:
        return out
    base: dict[tuple, bool] = {}
    for r in runs:
        if r["reward"] == "none" and r["task"] in tasks:
            key = (r["task"], r["seed"])
            base[key] = base.get(key, False) or first[id(r)] is not None
    never = {t for t in tasks if (c := out["none"]["per_task"][str(t)])["runs"] and not c["succeeded"]}
    for kind in out:
        if kind == "none":
            continue
        mine = [r for r in runs if r["reward"] == kind and r["task"] in tasks]
        counts = dict.fromkeys(("runs", "both", "this_only", "none_only", "neither"), 0)
        for r in mine:
            if (r["task"], r["seed"]) not in base:
                continue
            this, other = first[id(r)] is not None, base[(r["task"], r["seed"])]
            counts["runs"] += 1
            counts[("both" if other else "this_only") if this else ("none_only" if other else "neither")] += 1
        counts["on_tasks_none_never"] = sum(r["task"] in never and first[id(r)] is not None for r in mine)
        out[kind]["vs_none"] = counts
    return out


def _first_success(run: dict) -> int | None:
    return next((e["step"] for e in finished_episodes(run["folder"], run) if e["success"]), None)


def _expected(spec: dict) -> int:
    per_lang = (1 if spec.get("text") else len(spec["instructions"])) * len(spec["seeds"])
    cells = (fork_cells(spec["forks"], spec["rewards"]) if spec.get("forks") else
             [(t, k, None) for t in spec["tasks"] for k in spec["rewards"]])
    return sum(per_lang if KINDS[k].language else len(spec["seeds"]) for _, k, _ in cells)


def curves(grid_dir: str | Path, points: int = 50):
    """Cumulative successful episodes on a common step grid: {kind: {task: (runs, points)}}."""
    spec, runs = load_runs(grid_dir)
    grid = np.linspace(0, spec["steps"], points + 1)
    out: dict = {}
    for r in runs:
        eps = finished_episodes(r["folder"], r)
        c = cumulative_successes([e["step"] for e in eps], [e["success"] for e in eps], grid)
        out.setdefault(r["reward"], {}).setdefault(r["task"], []).append(c)
    return grid, {k: {t: np.array(v) for t, v in sorted(out[k].items())} for k in REWARD_KINDS if k in out}


def band(per_task: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over tasks (of per-task mean over runs) at every step point, with 95% bands
    (the band is the mean itself where there is no interval: one run per task)."""
    n = next(iter(per_task.values())).shape[1]
    mean, lo, hi = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        iv = mean_interval([v[:, j] for v in per_task.values()])
        mean[j] = iv["mean"]
        lo[j], hi[j] = iv["ci"] or (iv["mean"], iv["mean"])
    return mean, lo, hi
