"""Mean phi on the agent's own training play, recovered from a grid's episode records.

Under the potential form phi is 0 at an episode's start and at a terminal step, so an
episode's language return is lambda * sum_t (gamma phi_t - phi_{t-1}) = -lambda (1 - gamma)
sum_t phi_t (exactly for a terminated episode; a truncated one adds lambda * gamma * phi_T).
Summed over a run's episodes and divided by its steps, that is phi's mean per step: how loud
the language term was where the agent actually played. Potential-form runs only.

    python bench/mean_phi.py results/verify-100k [--gamma 0.99]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.experiments.stats import run_folders  # noqa: E402
from extlearn.kinds import KINDS  # noqa: E402
from extlearn.rl.records import read_episodes, read_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("grid", help="grid folder or pack")
    ap.add_argument("--gamma", type=float, default=0.99, help="the PPO preset's discount (fast, default: 0.99)")
    a = ap.parse_args()
    total: dict[tuple, list[float]] = defaultdict(lambda: [0.0, 0])
    for folder in run_folders(a.grid).values():
        ident = read_result(folder / "result.json")["identity"]
        if (not KINDS[ident["reward"]].shapes or "shaping" in ident or "zero_at_termination" in ident
                or not ident["lam"]):
            continue  # no term, or not the potential form
        for e in read_episodes(folder / "episodes.jsonl"):
            total[(ident["reward"], ident["task"])][0] -= e["language_return"] / (ident["lam"] * (1 - a.gamma))
            total[(ident["reward"], ident["task"])][1] += e["length"]
    rows = [{"reward": k, "task": t, "mean_phi": round(s / n, 3), "steps": n}
            for (k, t), (s, n) in sorted(total.items())]
    for r in rows:
        print(f"{r['reward']:>18} task {r['task']:>2}: mean phi {r['mean_phi']:.3f} over {r['steps']:,} steps")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
