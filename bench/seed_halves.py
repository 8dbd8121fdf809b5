"""A grid's paired ratios against ExtOnly on groups of its seeds: how far the whole grid's figure
rests on some of its seeds (a check after the fact, not a measure any spec fixed). Each group is
paired by task and seed, as `extlearn experiments report` pairs the whole grid.

    python bench/seed_halves.py GRID --kinds ext-learn random --seeds 0-4 5-9 [--json]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.experiments.stats import load_runs, paired  # noqa: E402


def seed_range(text: str) -> list[int]:
    m = re.fullmatch(r"(\d+)(?:-(\d+))?", text)
    if m is None:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a seed or a range of seeds like 0-4")
    seeds = list(range(int(m[1]), int(m[2] or m[1]) + 1))
    if not seeds:
        raise argparse.ArgumentTypeError(f"{text!r}: an empty range")
    return seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grid", type=Path)
    ap.add_argument("--kinds", nargs="+", required=True, help="reward kinds to pair with ExtOnly ('none')")
    ap.add_argument("--seeds", nargs="+", type=seed_range, required=True, help="groups of seeds: 0-4 5-9")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from extlearn.common.errors import ExtlearnError

    try:
        _, runs = load_runs(a.grid)
    except ExtlearnError as e:
        sys.exit(f"error: {e}")
    present = {r["reward"] for r in runs}
    if "none" in a.kinds:
        sys.exit("error: --kinds: 'none' is the base every kind is paired with, not a kind to pair")
    missing = [k for k in a.kinds + ["none"] if k not in present]
    if missing:
        sys.exit(f"error: {a.grid}: no runs of {', '.join(missing)} (it holds {', '.join(sorted(present))})")
    out = []
    for seeds in a.seeds:
        mine = [r for r in runs if r["seed"] in seeds]
        for kind in a.kinds:
            p = paired(mine, kind, "none")
            out.append({"seeds": f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0]), "kind": kind,
                        "pairs": p["pairs"], "auc_ratio": p.get("auc_ratio"), "ci": p.get("ci"),
                        "ci_unbounded": p.get("ci_unbounded", False), "auc_pairs_ahead": p.get("auc_pairs_ahead")})
    if a.json:
        print(json.dumps(out, indent=1))
        return
    for row in out:
        ci = ("[{:.2f}, {:.2f}]".format(*row["ci"]) if row["ci"] else
              "[unbounded]" if row["ci_unbounded"] else "[no interval]")
        ratio = "—" if row["auc_ratio"] is None else f"{row['auc_ratio']:.2f}"
        ahead = row["auc_pairs_ahead"] or {}
        print(f"seeds {row['seeds']}  {row['kind']:<16} pairs {row['pairs']:>3}  AUC / ExtOnly {ratio} {ci}  "
              f"ahead / level / behind {ahead.get('ahead', 0)} / {ahead.get('level', 0)} / {ahead.get('behind', 0)}")


if __name__ == "__main__":
    main()
