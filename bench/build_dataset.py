"""Time `extlearn data build` on the full human demo: the human part alone, the small build
(3,000 exploration clips over every room) and the default build (30,000 more wholly in the
training rooms), side by side in one run.

    python bench/build_dataset.py --demo ../shared/data/atari-demo/MontezumaRevenge.demo [--skip-default]

Prints seconds for each build, its ratio to the human part, and clip and description counts.
"""

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

from extlearn.data.build import BuildConfig, build  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--demo", required=True)
    ap.add_argument("--skip-default", action="store_true", help="only the human part and the small build")
    args = ap.parse_args()
    default = BuildConfig()
    builds = {"human only": replace(default, explore=0, explore_train=0),
              f"small: human + {default.explore} exploration": replace(default, explore_train=0)}
    if not args.skip_default:
        builds[f"default: + {default.explore_train} in training rooms"] = default
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, cfg) in enumerate(builds.items()):
            t = time.perf_counter()
            card = build(args.demo, f"{tmp}/{k}", cfg, log=lambda m: None)
            seconds = time.perf_counter() - t
            rows[name] = {"seconds": round(seconds, 1),
                          **{c: card["counts"][c] for c in ("clips", "human_clips", "descriptions")},
                          "demo_replay_seconds": card["seconds"]["replay"]}
    base = next(iter(rows.values()))["seconds"]
    for name, r in rows.items():
        print(f"{name:>42}: {r['seconds']:6.1f} s = {r['seconds'] / base:5.1f}x  ({r['clips']} clips, "
              f"{r['descriptions']} descriptions; demo replay {r['demo_replay_seconds']} s)")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
