"""PPO steps/s with no language reward, with LEARN's and with Ext-LEARN's (its crop memo off
and on, its model through onnxruntime: ``model_runtime = onnx``, and its contrastive phi:
``phi_contrast = contrast`` against 8 distractors and ``baseline``), on the same task and seed,
in one run; and image encodings per agent step.

    python bench/shaping_speed.py --learn-dir ../shared/data/learn \\
        [--ext-learn-run RUN_DIR] [--learn-run RUN_DIR] [--task 4] [--steps 4096] [--preset default] [--repeats 2]
        [--rows none ext-learn ext-learn-contrast ...]

``--ext-learn-run`` defaults to the model that ships; without ``--learn-run`` the LEARN row is
left out (LEARN's model does not ship). ``--rows`` runs only the rows named (default: all);
``contrast_cost`` is the contrastive phi's time per PPO step over the plain one's, less 1
(issue 42 asks for at most 0.10).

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
    memo = agent.CROP_MEMO
    rows = [("none", "none", None, memo, "torch", "none"), ("learn", "learn", "learn", memo, "torch", "none"),
            ("ext-learn-nomemo", "ext-learn", "ext", 0, "torch", "none"),
            ("ext-learn", "ext-learn", "ext", memo, "torch", "none"),
            ("ext-learn-onnx", "ext-learn", "ext", memo, "onnx", "none"),
            ("ext-learn-contrast", "ext-learn", "ext", memo, "torch", "contrast"),
            ("ext-learn-baseline", "ext-learn", "ext", memo, "torch", "baseline")]
    ap.add_argument("--rows", nargs="+", choices=[r[0] for r in rows], help="only these rows (default: all)")
    a = ap.parse_args()
    runs = {None: None, "learn": a.learn_run, "ext": a.ext_learn_run}
    rows = [(r[0], r[1], runs[r[2]], *r[3:]) for r in rows if not a.rows or r[0] in a.rows]
    rows = [r for r in rows if not (r[1] == "learn" and r[2] is None)]
    results, sps = {}, {r[0]: [] for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        # ext-learn twice: the crop memo off (as before it existed) and on (the default); the
        # two runs' records are the same (the memo changes no bit), only their speed differs.
        # Passes alternate the rows' order, so that warm-up and drift in the machine's load do
        # not favour whichever row runs first; each row's figure is its median over passes.
        for i in range(a.repeats):
            for label, reward, run, crop_memo, runtime, contrast in (rows if i % 2 == 0 else rows[::-1]):
                agent.CROP_MEMO = crop_memo
                r = train(TrainArgs(task=a.task, out=f"{tmp}/{i}/{label}", reward=reward, align_model=run,
                                    steps=a.steps, seed=a.seed, preset=a.preset, learn_dir=a.learn_dir,
                                    eval_steps=0, checkpoint_every=10**9, model_runtime=runtime,
                                    phi_contrast=contrast), progress=False)
                results.setdefault(label, r)
                sps[label].append(r["sps"])
                print(f"pass {i}  {label:<16}  {r['steps']:>6} steps in {r['train_wall_s']:>6.1f} s = "
                      f"{r['sps']:>6.1f} steps/s  image encodings {r['image_encodings']}", flush=True)
    agent.CROP_MEMO = memo
    for label in sps:
        results[label] = {**results[label], "sps": round(statistics.median(sps[label]), 1)}

    def speed(label):
        return results[label]["sps"] if label in results else None

    def ratio(label, over="none"):
        return round(speed(label) / speed(over), 3) if speed(label) and speed(over) else None

    def same(a, b):  # two rows' records alike but for their speed
        if a not in results or b not in results:
            return None
        return ({k: v for k, v in results[a].items() if k not in ("train_wall_s", "sps")}
                == {k: v for k, v in results[b].items() if k not in ("train_wall_s", "sps")})

    ext = results.get("ext-learn")
    plain_per_contrast = ratio("ext-learn", "ext-learn-contrast")  # = contrast's time per step / plain's
    out = {
        "sps_none": speed("none"),
        "sps_learn": speed("learn"),
        "sps_ext_learn": speed("ext-learn"),
        "sps_ext_learn_nomemo": speed("ext-learn-nomemo"),
        "ratio_learn": ratio("learn"),
        "ratio_ext_learn": ratio("ext-learn"),
        "ratio_ext_learn_nomemo": ratio("ext-learn-nomemo"),
        "sps_ext_learn_onnx": speed("ext-learn-onnx"),
        "ratio_ext_learn_onnx": ratio("ext-learn-onnx"),
        "sps_ext_learn_contrast": speed("ext-learn-contrast"),
        "sps_ext_learn_baseline": speed("ext-learn-baseline"),
        # time per PPO step of the contrastive phi over the plain one's, less 1 (issue 42: <= 0.10)
        "contrast_cost": round(plain_per_contrast - 1, 3) if plain_per_contrast else None,
        "baseline_cost": round(ratio("ext-learn", "ext-learn-baseline") - 1, 3)
        if ratio("ext-learn", "ext-learn-baseline") else None,
        "memo_runs_identical": same("ext-learn", "ext-learn-nomemo"),
        # frames encoded per agent step (each by every encoder of the run's feature set)
        "encodings_per_step": round(ext["image_encodings"] / ext["steps"], 4) if ext else None,
        "preset": a.preset,
        "task": a.task,
        "steps": a.steps,
        "repeats": a.repeats,
        "sps_per_pass": sps,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
