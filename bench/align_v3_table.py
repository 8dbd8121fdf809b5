"""The tables of results/align-v3/README.md from its eval JSONs: the candidates on the select
rooms and the tuning tasks (specs/align-v3.sh's rule, recomputed; the second comparison's,
specs/align-v3b.sh, from eval-v3b/), the calibration choice (specs/align-v3-calibration.sh, from
eval-calibration/), and the chosen run's reads on the test rooms and all 15 tasks
(specs/align-v3-read.sh), uncalibrated and calibrated.

    python bench/align_v3_table.py results/align-v3
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def candidates(ev: Path) -> tuple[dict, str]:
    rows = {}
    for f in sorted(ev.glob("*.select.json")):
        r = json.loads(f.read_text())
        tuning = r["phi_on_play"]["all"]["per_task"]
        rows[f.name.split(".")[0]] = {
            "select_same_room": r["select"]["accuracy_same_room"],
            "select_auroc_same_room": r["select"]["auroc_same_room"],
            "select_ece_same_room": r["select"]["ece_same_room"],
            "order_accuracy": r["select"]["order_accuracy"],
            "order_accuracy_shuffled_frames": r["select"]["order_accuracy_shuffled_frames"],
            "altered_accuracy": r["select"].get("altered_accuracy"),
            "altered_accuracy_shuffled_frames": r["select"].get("altered_accuracy_shuffled_frames"),
            "tuning_spearman": sum(t["spearman"] or 0.0 for t in tuning) / len(tuning),
            "tuning_auroc_near_far": sum(t["auroc_near_far"] or 0.5 for t in tuning) / len(tuning),
            "tuning_spearman_solution": [t["spearman_solution"] for t in tuning],
        }
    base = rows["base"]
    eligible = {n: r for n, r in rows.items() if n not in ("base", "shuffled")
                and r["select_same_room"] >= base["select_same_room"] - 0.02}
    best = max(eligible, key=lambda n: eligible[n]["tuning_spearman"], default=None)
    chosen = best if best and eligible[best]["tuning_spearman"] >= base["tuning_spearman"] + 0.05 else "base"
    return rows, chosen


def read(r: dict) -> dict:
    play = r.get("phi_on_play", {}).get("all", {})
    out = {"calibration": r.get("calibration"), "temperature": r["temperature"], "digest": r["digest"]}
    for split in ("test", "select"):
        m = r[split]
        out[split] = {k: m.get(k) for k in ("accuracy_same_room", "auroc_same_room", "accuracy", "auroc",
                                            "ece_same_room", "ece", "order_accuracy", "order_accuracy_shuffled_frames",
                                            "altered_accuracy", "altered_accuracy_shuffled_frames",
                                            "text_prior_accuracy_same_room")}
    out["task_retrieval_top1"], out["task_retrieval_top3"] = r.get("task_retrieval_top1"), r.get("task_retrieval_top3")
    rise = r.get("phi_rise", {})
    out["phi_rise"] = {k: rise.get(k) for k in ("own_above_others", "own_above_random", "mean_margin_others")}
    out["phi_on_play"] = {k: play.get(k) for k in ("median_auroc_near_far", "median_spearman",
                                                   "median_spearman_solution", "tasks_spearman_solution_at_least_half",
                                                   "median_mean_phi", "median_fires")}
    if play:
        out["phi_on_play"]["per_task"] = {t["task"]: (t["auroc_near_far"], t["spearman_solution"])
                                          for t in play["per_task"]}
    return out


def main() -> None:
    root = Path(sys.argv[1])
    rows, chosen = candidates(root / "eval")
    for name, r in rows.items():
        print(name, json.dumps(r))
    print("chosen:", chosen)
    if (root / "eval-v3b").is_dir():
        rows, chosen = candidates(root / "eval-v3b")
        for name, r in rows.items():
            print("v3b", name, json.dumps(r))
        print("v3b chosen:", chosen)
    for f in sorted((root / "eval-calibration").glob("*.select.json")):
        print("calibration", f.name.split(".")[0], "select same-room ECE",
              json.loads(f.read_text())["select"]["ece_same_room"])
    for f in sorted((root / "eval").glob("*.json")):
        if not f.name.endswith(".select.json"):
            print(f.name, json.dumps(read(json.loads(f.read_text()))))


if __name__ == "__main__":
    main()
