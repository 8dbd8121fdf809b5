"""Time `extlearn data build` on the full human demo: the human part alone, then the default
exploration on top, side by side in one run.

    python bench/build_dataset.py --demo ../shared/data/atari-demo/MontezumaRevenge.demo

Prints seconds for each build and the ratio, plus clip and description counts.
"""

import argparse
import json
import os
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from extlearn.data.build import BuildConfig, build  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--demo", required=True)
    ap.add_argument("--explore", type=int, default=BuildConfig().explore)
    args = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, explore in (("human only", 0), (f"human + {args.explore} exploration", args.explore)):
            t = time.perf_counter()
            card = build(args.demo, f"{tmp}/{explore}", BuildConfig(explore=explore), log=lambda m: None)
            seconds = time.perf_counter() - t
            rows[name] = {"seconds": round(seconds, 1), **{k: card["counts"][k] for k in ("clips", "human_clips", "descriptions")},
                          "demo_replay_seconds": card["seconds"]["replay"]}
    for name, r in rows.items():
        print(f"{name:>32}: {r['seconds']:6.1f} s  ({r['clips']} clips, {r['descriptions']} descriptions; demo replay {r['demo_replay_seconds']} s)")
    a, b = rows.values()
    print(f"{'ratio (with exploration / human)':>32}: {b['seconds'] / a['seconds']:.2f}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
