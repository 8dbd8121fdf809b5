"""Where in training the successes come: a grid's training successes per step bin, each
shaped kind beside its ExtOnly partners (same task and seed, the pairs the report uses), and
the final policy's evaluation successes as the last column.

A success AUC ratio below 1 with a final-policy ratio above 1 means the shaped agent starts
slower and ends better; the per-bin ratios say when it overtakes, which is what a larger
budget would buy (the AUC weighs the late bins as much as the early ones).

    python bench/success_by_phase.py GRID [--base GRID] [--bins 4] [--project STEPS] [--json]

``--project STEPS`` adds an extrapolation, not a measurement: each run's AUC at a budget of
STEPS if after its last training step it went on succeeding at its final policy's evaluated
rate (successes per evaluation step). It says what a larger budget would give if nothing
else changed; a run that trains on improves further, one that collapses does not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.experiments.stats import load_runs  # noqa: E402
from extlearn.rl.records import read_episodes, read_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grid", type=Path)
    ap.add_argument("--base", type=Path, help="grid holding the ExtOnly partners (default: GRID itself)")
    ap.add_argument("--bins", type=int, default=4)
    ap.add_argument("--project", type=int, help="also the AUC ratio extrapolated to this budget (see above)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from extlearn.common.errors import ExtlearnError

    try:
        spec, runs = load_runs(a.grid)
        if a.base:
            runs = ([r for r in runs if r["reward"] != "none"]
                    + [r for r in load_runs(a.base)[1] if r["reward"] == "none"])
    except ExtlearnError as e:
        sys.exit(f"error: {e}")
    if a.bins < 1:
        sys.exit("error: --bins: expected a positive number")
    steps = int(spec["steps"])
    edges = [steps * k // a.bins for k in range(a.bins + 1)]

    def per_bin(run) -> list[int]:
        return successes_per_bin(run, steps, a.bins)

    def projected_auc(run) -> float:
        return projected_run_auc(run, a.project)

    by_key = {(r["reward"], r["task"], r["seed"]): r for r in runs}
    rows = []
    for kind in sorted({r["reward"] for r in runs} - {"none"}):
        keys = sorted((t, s) for (k, t, s) in by_key if k == kind and ("none", t, s) in by_key)
        if not keys:
            continue
        mine = [per_bin(by_key[(kind, *k)]) for k in keys]
        base = [per_bin(by_key[("none", *k)]) for k in keys]
        fm = sum(by_key[(kind, *k)]["final_successes"] or 0 for k in keys)
        fb = sum(by_key[("none", *k)]["final_successes"] or 0 for k in keys)
        rows.append({
            "reward": kind, "pairs": len(keys),
            "bins": [f"{edges[i] // 1000}-{edges[i + 1] // 1000}k" for i in range(a.bins)],
            "successes": [sum(c[i] for c in mine) for i in range(a.bins)],
            "none_successes": [sum(c[i] for c in base) for i in range(a.bins)],
            "final": fm, "none_final": fb,
        })
        if a.project:
            rows[-1]["projected_auc_ratio"] = (sum(projected_auc(by_key[(kind, *k)]) for k in keys)
                                               / max(1e-12, sum(projected_auc(by_key[("none", *k)]) for k in keys)))
    if a.json:
        print(json.dumps(rows))
    else:
        print_rows(rows, a.project)


def successes_per_bin(run, steps: int, bins: int) -> list[int]:
    counts = [0] * bins
    for e in read_episodes(run["folder"] / "episodes.jsonl"):
        if e["success"] and e["step"] <= steps:
            counts[min(bins - 1, (e["step"] - 1) * bins // steps)] += 1
    return counts


def projected_run_auc(run, budget: int) -> float:
    """AUC over [0, budget]: the measured successes, then a constant rate from the last step."""
    eps = read_episodes(run["folder"] / "episodes.jsonl")
    area = sum(budget - e["step"] for e in eps if e["success"] and e["step"] <= budget)
    ev = read_result(run["folder"] / "result.json").get("eval") or {}
    rate = (ev.get("successes") or 0) / ev["steps"] if ev.get("steps") else 0.0
    start = run["steps_done"]
    if budget > start:
        area += rate * (budget - start) ** 2 / 2  # successes at `rate` per step from `start` on
    return area / budget


def print_rows(rows: list[dict], project: int | None) -> None:
    def ratio(x, y):
        return f"{x / y:.2f}" if y else "-"

    for row in rows:
        cells = [f"{m}/{b} ({ratio(m, b)})" for m, b in zip(row["successes"], row["none_successes"], strict=True)]
        print(f"{row['reward']:>9} vs ExtOnly, {row['pairs']} pairs: "
              "training successes per bin (shaped/ExtOnly, ratio)")
        print("    " + "  ".join(f"{b}: {c}" for b, c in zip(row["bins"], cells, strict=True))
              + f"  final policy: {row['final']}/{row['none_final']} ({ratio(row['final'], row['none_final'])})")
        if "projected_auc_ratio" in row:
            print(f"    AUC ratio extrapolated to {project:,} steps at the final policies' rates: "
                  f"{row['projected_auc_ratio']:.2f}")


if __name__ == "__main__":
    main()
