"""PPO steps/s with no language reward, with LEARN's and with Ext-LEARN's (its crop memo off
and on, and its model through onnxruntime: ``model_runtime = onnx``), on the same task and seed,
in one run; and image encodings per agent step.

    python bench/shaping_speed.py --learn-dir ../shared/data/learn \\
        [--ext-learn-run RUN_DIR] [--learn-run RUN_DIR] [--task 4] [--steps 4096] [--preset default] [--repeats 2]

``--ext-learn-run`` defaults to the model that ships; without ``--learn-run`` the LEARN row is
left out (LEARN's model does not ship).

Steps/s are training steps over training wall time (model loading and the final evaluation
excluded), the median over ``--repeats`` passes that alternate the rows' order. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.align.shipped import default_run  # noqa: E402
from extlearn.encoders import agent  # noqa: E402
from extlearn.rl.args import TrainArgs  # noqa: E402
from extlearn.rl.train import train  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-dir", required=True)
    ap.add_argument("--ext-learn-run", default=default_run("ext-learn"))
    ap.add_argument("--learn-run")
    ap.add_argument("--task", type=int, default=4)
    ap.add_argument("--steps", type=int, default=4096)
    ap.add_argument("--preset", default="default",
                    help="default: frame skip 4, 8 envs; learn: LEARN's (skip 2-4, 1 env)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=2, help="passes over the rows, alternating their order")
    a = ap.parse_args()
    memo = agent.CROP_MEMO
    rows = [("none", "none", None, memo, "torch"), ("learn", "learn", a.learn_run, memo, "torch"),
            ("ext-learn-nomemo", "ext-learn", a.ext_learn_run, 0, "torch"),
            ("ext-learn", "ext-learn", a.ext_learn_run, memo, "torch"),
            ("ext-learn-onnx", "ext-learn", a.ext_learn_run, memo, "onnx")]
    rows = [r for r in rows if not (r[1] == "learn" and r[2] is None)]
    results, sps = {}, {r[0]: [] for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        # ext-learn twice: the crop memo off (as before it existed) and on (the default); the
        # two runs' records are the same (the memo changes no bit), only their speed differs.
        # Passes alternate the rows' order, so that warm-up and drift in the machine's load do
        # not favour whichever row runs first; each row's figure is its median over passes.
        for i in range(a.repeats):
            for label, reward, run, crop_memo, runtime in (rows if i % 2 == 0 else rows[::-1]):
                agent.CROP_MEMO = crop_memo
                r = train(TrainArgs(task=a.task, out=f"{tmp}/{i}/{label}", reward=reward, align_model=run,
                                    steps=a.steps, seed=a.seed, preset=a.preset, learn_dir=a.learn_dir,
                                    eval_steps=0, checkpoint_every=10**9, model_runtime=runtime), progress=False)
                results.setdefault(label, r)
                sps[label].append(r["sps"])
                print(f"pass {i}  {label:<16}  {r['steps']:>6} steps in {r['train_wall_s']:>6.1f} s = "
                      f"{r['sps']:>6.1f} steps/s  image encodings {r['image_encodings']}", flush=True)
    agent.CROP_MEMO = memo
    for label in sps:
        results[label] = {**results[label], "sps": round(statistics.median(sps[label]), 1)}
    ext = results["ext-learn"]
    same = {k: v for k, v in ext.items() if k not in ("train_wall_s", "sps")} == {
        k: v for k, v in results["ext-learn-nomemo"].items() if k not in ("train_wall_s", "sps")}
    out = {
        "sps_none": results["none"]["sps"],
        "sps_learn": results["learn"]["sps"] if "learn" in results else None,
        "sps_ext_learn": ext["sps"],
        "sps_ext_learn_nomemo": results["ext-learn-nomemo"]["sps"],
        "ratio_learn": round(results["learn"]["sps"] / results["none"]["sps"], 3) if "learn" in results else None,
        "ratio_ext_learn": round(ext["sps"] / results["none"]["sps"], 3),
        "ratio_ext_learn_nomemo": round(results["ext-learn-nomemo"]["sps"] / results["none"]["sps"], 3),
        "sps_ext_learn_onnx": results["ext-learn-onnx"]["sps"],
        "ratio_ext_learn_onnx": round(results["ext-learn-onnx"]["sps"] / results["none"]["sps"], 3),
        "memo_runs_identical": same,
        # frames encoded per agent step (each by every encoder of the run's feature set)
        "encodings_per_step": round(ext["image_encodings"] / ext["steps"], 4),
        "preset": a.preset,
        "task": a.task,
        "steps": a.steps,
        "repeats": a.repeats,
        "sps_per_pass": sps,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
