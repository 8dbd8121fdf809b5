"""The shaping-recipe tuning table: several grids (one recipe each) on the tuning tasks, every
shaped run paired with the ExtOnly run of the same task and seed (from whichever grid holds
it, with the same PPO preset and advantage normalisation), AUC and final-policy successes as
paired ratios with 95% intervals (extlearn's experiments statistics), and per task the ratio
of mean AUCs. The choosing figure is the geometric mean over the tuning tasks of that
per-task ratio: each task counts alike whatever its AUC scale (the paired ratio of means is
dominated by the task with the largest AUCs).

    python bench/tuning_table.py GRID [GRID ...] [--base GRID] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.experiments.stats import load_runs, mean_interval, paired  # noqa: E402

SHAPING = ("lam", "form", "shaping", "shaping_obs", "phi_floor", "full_window", "phi_smooth", "zero_at_termination",
           "normalize_advantage", "preset")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grids", nargs="+", type=Path)
    ap.add_argument("--base", type=Path, help="grid whose ExtOnly runs are the partners (default: every grid's)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from extlearn.common.errors import ExtlearnError

    try:  # a file among the globbed folders (a README) is passed over
        loaded = {g: load_runs(g) for g in a.grids if g.is_dir()}
    except ExtlearnError as e:
        sys.exit(f"error: {e}")
    base_runs = load_runs(a.base)[1] if a.base else [r for _, rs in loaded.values() for r in rs]
    # ExtOnly partners with the default PPO settings of the shaped runs (same preset, same advantage normalisation)
    rows = []
    for g, (_spec, runs) in loaded.items():
        for kind in sorted({r["reward"] for r in runs}):
            mine = [r for r in runs if r["reward"] == kind]
            key = (mine[0]["preset"], mine[0].get("normalize_advantage", True))
            partners = [r for r in base_runs if r["reward"] == "none"
                        and (r["preset"], r.get("normalize_advantage", True)) == key]
            tasks = sorted({r["task"] for r in mine})
            row = {"grid": g.name, "reward": kind, "runs": len(mine), "tasks": tasks,
                   "recipe": {k: mine[0].get(k) for k in SHAPING if mine[0].get(k) is not None}}
            means = {m: {t: mean_interval([[r[m] for r in mine if r["task"] == t]])["mean"] for t in tasks}
                     for m in ("auc", "final_successes")}
            for m in means:
                row[m] = {str(t): round(v, 2) for t, v in means[m].items()}
            if kind != "none":
                base_auc = {t: [r["auc"] for r in partners if r["task"] == t] for t in tasks}
                per_task = {str(t): round(means["auc"][t] / (sum(base_auc[t]) / len(base_auc[t])), 3)  # rounded once
                            for t in tasks if base_auc[t] and sum(base_auc[t]) > 0}
                row["auc_ratio_per_task"] = per_task
                if per_task:  # the choosing figure: every tuning task counts alike, whatever its AUC scale
                    import math

                    row["auc_ratio_geomean"] = round(math.exp(sum(math.log(max(v, 1e-3)) for v in per_task.values())
                                                              / len(per_task)), 3)
                p = paired(mine + partners, kind, "none")
                row["paired"] = {"pairs": p["pairs"], "auc_ratio": p.get("auc_ratio"), "auc_ci": p.get("ci"),
                                 "auc_unbounded": p.get("ci_unbounded"),
                                 "final_ratio": p.get("final_successes_ratio"), "final_ci": p.get("final_successes_ci"),
                                 "final_unbounded": p.get("final_successes_ci_unbounded")}
            rows.append(row)
    if a.json:
        print(json.dumps(rows))
        return

    def fmt(r, ci, unbounded=False):
        if r is None:
            return "-"
        return f"{r:.2f}" + (" [unbounded]" if unbounded else "" if ci is None else f" [{ci[0]:.2f}, {ci[1]:.2f}]")

    print(f"{'grid':<12} {'reward':<10} {'runs':>4}  {'AUC per task':<28} {'final per task':<26} "
          f"{'AUC ratio per task':<26} {'geo-mean':>8}  {'AUC / ExtOnly (paired)':<24} {'final / ExtOnly':<22}")
    for r in rows:
        p = r.get("paired", {})
        print(f"{r['grid']:<12} {r['reward']:<10} {r['runs']:>4}  {json.dumps(r['auc']):<28} "
              f"{json.dumps(r['final_successes']):<26} {json.dumps(r.get('auc_ratio_per_task', {})):<26} "
              f"{r.get('auc_ratio_geomean', '-'):>8}  "
              f"{fmt(p.get('auc_ratio'), p.get('auc_ci'), p.get('auc_unbounded')):<24} "
              f"{fmt(p.get('final_ratio'), p.get('final_ci'), p.get('final_unbounded')):<22}")


if __name__ == "__main__":
    main()
