"""Seeds a paired comparison needs, recomputed from a pack: for each ratio of mean success AUC
(default 1.2 and 1.3), the seeds per task for 80% power at two-sided alpha 0.05, from the spread
of the pack's own pairs (the grids' power statements: `grep -il power specs/*`).

    python bench/power.py results/verify-report/v3:ext-learn        # against the same pack's ExtOnly
    python bench/power.py results/verify-report/v3:ext-learn results/verify-report/v3-wrongwords:ext-learn
    python bench/power.py results/verify-100k:ext-learn --ratio 2.2 1.55 1.3 [--seeds 5-9] [--json]

Pairs are runs of the same task and seed (a seed's instructions averaged first), as `extlearn
experiments report` pairs them; a task with fewer than 2 pairs has no spread and is left out. Both
methods are a normal approximation (z quantiles; a t test at a few seeds needs somewhat more), and
both take the pack's observed spread as the truth at every ratio: a planning figure, not a result.

- log-ratio: each pair's d = log((a + 1) / (b + 1)) (1 added to both AUCs so that a run at 0
  counts; --offset), sigma = the SD of d over all pairs (tasks pooled), a test of mean d = 0:
  pairs = ((z_{1-alpha/2} + z_power) sigma / log r)^2, seeds per task = pairs / tasks.
  Per task alone: the same with that task's SD.
- ratio of means (the report's measure: its Fieller interval leaves out 1 exactly when the paired
  difference's t test rejects): the grid's difference of means at ratio r is (r - 1) m_b, m_b the
  base's mean over tasks of its task means, with variance sum_t s_t^2 / (n T^2), s_t the SD of task
  t's paired differences a - b: n = (z_{1-alpha/2} + z_power)^2 sum_t s_t^2 / (T ((r - 1) m_b))^2.
  Per task alone: n_t = ((z_{1-alpha/2} + z_power) s_t / ((r - 1) m_{b,t}))^2.
Beside each figure, the power the pack's own seeds give at that ratio. `--seeds` keeps some seeds
only (e.g. those trained on one machine); the ratio-of-means rows give the base's mean per task.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from paired_packs import runs_of, side  # noqa: E402
from seed_halves import seed_range  # noqa: E402

from extlearn.cli import Parser  # noqa: E402
from extlearn.experiments.stats import paired  # noqa: E402


def _z(p: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(p))


def _power(effect: float, se: float, alpha: float) -> float:
    """P(a two-sided z test at alpha rejects) when the estimate's mean is effect and its SE se."""
    from scipy.stats import norm

    z = abs(effect) / se
    return float(norm.cdf(z - _z(1 - alpha / 2)) + norm.cdf(-z - _z(1 - alpha / 2)))


def pairs_needed_log_ratio(sd: float, ratio: float, alpha: float = 0.05, power: float = 0.8) -> float:
    """Pairs for a test of mean log ratio = 0 to reach ``power`` when it is log(ratio), at SD ``sd``."""
    return ((_z(1 - alpha / 2) + _z(power)) * sd / math.log(ratio)) ** 2


def seeds_needed_ratio_of_means(sds: list[float], base_means: list[float], ratio: float, alpha: float = 0.05,
                                power: float = 0.8) -> float | None:
    """Seeds per task for the mean over T tasks of the paired differences (SDs ``sds``) to tell
    (ratio - 1) x the base's mean over tasks of ``base_means`` from 0; None without a base to scale."""
    m_b = sum(base_means) / len(base_means)
    if m_b <= 0:
        return None
    return (_z(1 - alpha / 2) + _z(power)) ** 2 * sum(s * s for s in sds) / (len(sds) * (ratio - 1) * m_b) ** 2


def pairs_by_task(runs: list[dict], this: str = "this", against: str = "against") -> dict[int, list[tuple]]:
    """{task: [(this AUC, against AUC), ...]} over the (task, seed) pairs both kinds ran."""
    by: dict[tuple, dict[str, list[float]]] = {}
    for r in runs:
        if r["final_successes"] is not None:
            by.setdefault((r["task"], r["seed"]), {}).setdefault(r["reward"], []).append(r["auc"])
    out: dict[int, list[tuple]] = {}
    for (task, _seed), kinds in sorted(by.items()):
        if this in kinds and against in kinds:
            out.setdefault(task, []).append((sum(kinds[this]) / len(kinds[this]),
                                             sum(kinds[against]) / len(kinds[against])))
    return out


def _sd(x: list[float]) -> float:
    m = sum(x) / len(x)
    return math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1))


def power_table(by_task: dict[int, list[tuple]], ratios: list[float], alpha: float = 0.05, power: float = 0.8,
                offset: float = 1.0) -> dict:
    """Both methods' seeds per task (and the power of the pack's own seeds) at each ratio."""
    by_task = {t: v for t, v in by_task.items() if len(v) >= 2}
    if not by_task:
        raise ValueError("no task with 2 or more pairs: no spread to plan from")
    n_tasks = len(by_task)
    seeds_have = min(len(v) for v in by_task.values())
    za = _z(1 - alpha / 2)
    logs = {t: [math.log((a + offset) / (b + offset)) for a, b in v] for t, v in by_task.items()}
    diffs = {t: [a - b for a, b in v] for t, v in by_task.items()}
    base = {t: sum(b for _, b in v) / len(v) for t, v in by_task.items()}
    mine = {t: sum(a for a, _ in v) / len(v) for t, v in by_task.items()}

    def log_rows(d: list[float], tasks: int) -> dict:
        sd = _sd(d)
        row = {"pairs": len(d), "sd": sd, "mean": sum(d) / len(d), "at": {}}
        for r in ratios:
            need = pairs_needed_log_ratio(sd, r, alpha, power)
            row["at"][str(r)] = {"pairs": math.ceil(need), "seeds_per_task": math.ceil(need / tasks),
                                 "power_at_pack": _power(math.log(r), sd / math.sqrt(len(d)), alpha)}
        return row

    def mean_rows(sds: list[float], means: list[float], n: int, this: list[float]) -> dict:
        m_b = sum(means) / len(means)
        row = {"mean": sum(this) / len(this), "base_mean": m_b, "sd_diff": sds if len(sds) > 1 else sds[0], "at": {}}
        for r in ratios:
            need = seeds_needed_ratio_of_means(sds, means, r, alpha, power)
            se = math.sqrt(sum(s * s for s in sds) / n) / len(sds)
            row["at"][str(r)] = None if need is None else {
                "seeds_per_task": math.ceil(need), "power_at_pack": _power((r - 1) * m_b, se, alpha) if se else 1.0}
        return row

    pooled = [x for t in by_task for x in logs[t]]
    return {
        "tasks": sorted(by_task), "pairs": len(pooled), "seeds_per_task_in_pack": seeds_have,
        "alpha": alpha, "power": power, "ratios": ratios, "z": {"1-alpha/2": za, "power": _z(power)},
        "log_ratio": {"how": f"d = log((a + {offset:g}) / (b + {offset:g})) per pair; SD over all pairs; pairs = "
                             "((z_{1-alpha/2} + z_power) SD / log r)^2; seeds per task = pairs / tasks",
                      "offset": offset, "all": log_rows(pooled, n_tasks),
                      "per_task": {str(t): log_rows(logs[t], 1) for t in by_task}},
        "ratio_of_means": {"how": "n = (z_{1-alpha/2} + z_power)^2 sum_t s_t^2 / (T (r - 1) m_b)^2, s_t the SD of "
                                  "task t's paired differences, m_b the base's mean over tasks of task means",
                           "all": mean_rows([_sd(diffs[t]) for t in by_task], list(base.values()), seeds_have,
                                            list(mine.values())),
                           "per_task": {str(t): mean_rows([_sd(diffs[t])], [base[t]], len(by_task[t]), [mine[t]])
                                        for t in by_task}},
    }


def _cells(row: dict, ratios: list[float]) -> str:
    out = []
    for r in ratios:
        c = row["at"][str(r)]
        out.append(f"{'—':>16}" if c is None else f"{c['seeds_per_task']:>6} ({c['power_at_pack']:.2f})   ")
    return "".join(out)


def main() -> None:
    ap = Parser(prog="power.py", description=__doc__.splitlines()[0])
    ap.add_argument("this", type=side, help="PACK:KIND measured ...")
    ap.add_argument("against", type=side, nargs="?", help="... against PACK:KIND (default: the first pack's none)")
    ap.add_argument("--ratio", type=float, nargs="+", default=[1.2, 1.3], help="ratios of means to detect")
    ap.add_argument("--power", type=float, default=0.8)
    ap.add_argument("--alpha", type=float, default=0.05, help="two-sided")
    ap.add_argument("--offset", type=float, default=1.0, help="added to both AUCs before the log ratio")
    ap.add_argument("--seeds", type=seed_range, help="only these seeds: 5-9")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    against = a.against or (a.this[0], "none")
    if any(r <= 1 for r in a.ratio) or not 0 < a.alpha < 1 or not 0 < a.power < 1 or a.offset <= 0:
        sys.exit("error: --ratio must be above 1, --alpha and --power between 0 and 1, --offset above 0")
    this, base = runs_of(*a.this, "this"), runs_of(*against, "against")
    if {r["folder"].name for r in this} & {r["folder"].name for r in base}:
        sys.exit("error: the same runs on both sides (the same run ids)")
    runs = [r for r in this + base if a.seeds is None or r["seed"] in a.seeds]
    try:
        out = power_table(pairs_by_task(runs), a.ratio, a.alpha, a.power, a.offset)
    except ValueError as e:
        sys.exit(f"error: {e}")
    p = paired(runs, "this", "against")
    out = {"this": f"{a.this[0]}:{a.this[1]}", "against": f"{against[0]}:{against[1]}",
           "seeds": None if a.seeds is None else f"{a.seeds[0]}-{a.seeds[-1]}",
           "observed_auc_ratio": p.get("auc_ratio"), "observed_ci": p.get("ci"), **out}
    if a.json:
        print(json.dumps(out, indent=1))
        return
    ci = "[{:.2f}, {:.2f}]".format(*out["observed_ci"]) if out["observed_ci"] else "[no bounded interval]"
    print(f"{out['this']} against {out['against']}{'' if a.seeds is None else ', seeds ' + out['seeds']}: "
          f"{out['pairs']} pairs on tasks "
          f"{', '.join(map(str, out['tasks']))} (at least {out['seeds_per_task_in_pack']} seeds a task); "
          f"AUC ratio {out['observed_auc_ratio']:.2f} {ci}")
    print(f"seeds per task for {a.power:.0%} power, two-sided alpha {a.alpha:g}, normal approximation "
          "(in brackets: the power of the pack's own seeds)")
    print(f"{'method':<16}{'scope':<10}{'spread; means this / base':<30}"
          + "".join(f"ratio {r:<10g}" for r in a.ratio))
    lr, rm = out["log_ratio"], out["ratio_of_means"]
    print(f"{'log-ratio':<16}{'all tasks':<10}{'SD ' + format(lr['all']['sd'], '.3f'):<30}{_cells(lr['all'], a.ratio)}")
    for t, row in lr["per_task"].items():
        print(f"{'':<16}{'task ' + t:<10}{'SD ' + format(row['sd'], '.3f'):<30}{_cells(row, a.ratio)}")
    for scope, row in [("all tasks", rm["all"]), *((f"task {t}", row) for t, row in rm["per_task"].items())]:
        sd = "" if isinstance(row["sd_diff"], list) else f"SD {row['sd_diff']:.1f}; "
        spread = f"{sd}{row['mean']:.1f} / {row['base_mean']:.1f}"
        print(f"{'ratio of means' if scope == 'all tasks' else '':<16}{scope:<10}{spread:<30}{_cells(row, a.ratio)}")
    print(f"log-ratio: {lr['how']}.\nratio of means: {rm['how']}.")


if __name__ == "__main__":
    main()
