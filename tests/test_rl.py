"""PPO runs: episode records, result, resume after a kill, errors before training; AUC."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from extlearn.common.errors import ExtlearnError
from extlearn.rl.args import TrainArgs
from extlearn.rl.metrics import auc, cumulative_successes
from extlearn.rl.records import read_episodes
from extlearn.rl.train import train

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.unit
def test_auc_against_hand_computed_values():
    # successes at steps 250 and 500 of a 1,000-step budget: area 750 + 500 = 1,250 -> 1.25
    assert auc([100, 250, 400, 500], [False, True, False, True], 1000) == pytest.approx(1.25)
    assert auc([], [], 1000) == 0.0
    assert auc([1000], [True], 1000) == 0.0  # a success at the very end adds no area
    assert auc([0], [True], 1000) == 1.0
    assert auc([100, 1200], [True, True], 1000) == pytest.approx(0.9)  # after the budget: ignored
    assert list(cumulative_successes([100, 250, 500], [True, False, True], [0, 100, 300, 600])) == [0, 1, 1, 2]
    assert list(cumulative_successes([], [], [0, 10])) == [0, 0]


def test_short_ppo_run_writes_records_and_result(tiny_runs, learn_dir, tmp_path):
    args = TrainArgs(task=4, out=str(tmp_path / "run"), reward="ext-learn", align_model=str(tiny_runs["ext-learn"]),
                     steps=320, eval_steps=300, checkpoint_every=128, learn_dir=str(learn_dir))
    r = train(args, progress=False)
    out = tmp_path / "run"
    eps = read_episodes(out / "episodes.jsonl")
    assert r["steps"] == 320 and r["episodes"] == len(eps) >= 1
    assert set(eps[0]) == {"step", "success", "length", "env_return", "language_return", "lethal_touches"}
    assert all(0 < e["step"] <= 320 for e in eps) and [e["step"] for e in eps] == sorted(e["step"] for e in eps)
    assert r["eval"]["steps"] == 300 and r["eval"]["episodes"] >= 1 and r["final_successes"] == r["eval"]["successes"]
    assert r["instruction_text"] and r["image_encodings"] > 0
    assert (out / "checkpoint" / "policy.safetensors").is_file() and any((out / "tb").rglob("events.*"))
    t = time.time()
    assert train(args, progress=False) == r  # a finished run is not run again
    assert time.time() - t < 2


def test_killed_run_resumes_its_step_count(learn_dir, tmp_path):
    """As the README types it: --out a one-part folder relative to the current one (its parent is
    ".", which once broke the resume)."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "extlearn", "rl", "train", "--task", "6", "--steps", "1280", "--seed", "3",
           "--recipe", "bare", "--out", "run", "--checkpoint-every", "128", "--eval-steps", "0", "--json",
           "--learn-dir", str(learn_dir)]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    state = out / "checkpoint" / "state.json"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if state.is_file() and json.loads(state.read_text())["steps"] >= 256:
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = json.loads(state.read_text())
    assert not (out / "result.json").exists() and 256 <= saved["steps"] < 1280
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    r = json.loads(done.stdout.strip().splitlines()[-1])
    assert r["steps"] == 1280
    eps = read_episodes(out / "episodes.jsonl")
    steps = [e["step"] for e in eps]
    assert steps == sorted(steps) and len(steps) == r["episodes"]
    assert r["sps"] is not None  # it trained only the remaining steps: measured on those


def test_errors_come_before_training(tiny_runs, learn_dir, tmp_path):
    base = dict(task=4, reward="ext-learn", align_model=str(tiny_runs["ext-learn"]), steps=64, learn_dir=str(learn_dir))
    cases = [
        (dict(instruction=4), "instruction 4: expected one of 1, 2, 3"),
        (dict(seed=-1), "seed -1: expected an integer in 0..4,294,967,295"),
        (dict(steps=10**20), "steps 100000000000000000000: expected an integer in 1..1,000,000,000"),
        (dict(lam=-1.0), "lam -1.0: expected a number in 0..1000"),
        (dict(reward="lang"), "expected one of none, random, learn, ext-learn"),
        (dict(task=16), "unknown task 16"),
        (dict(lam=float("inf")), "lam must be a finite number"),
        (dict(reward="learn", align_model=None), "needs an alignment run"),
        (dict(learn_dir=str(tmp_path / "nowhere")), "LEARN's data folder"),
        (dict(reward="none", align_model=None, text="go left"), "reward none reads no instruction"),
        (dict(text=""), "text: expected words"),
    ]
    for i, (change, message) in enumerate(cases):
        out = tmp_path / f"r{i}"
        with pytest.raises(ExtlearnError, match=message):
            train(TrainArgs(out=str(out), **{**base, **change}), progress=False)
        assert not out.exists(), "nothing written before the checks pass"
    train(TrainArgs(out=str(tmp_path / "a"), **{**base, "eval_steps": 0}), progress=False)
    with pytest.raises(ExtlearnError, match="holds a different run"):
        train(TrainArgs(out=str(tmp_path / "a"), **{**base, "seed": 1}), progress=False)


def test_cli_rejects_a_lambda_that_is_not_a_number(learn_dir):
    p = subprocess.run([sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--out", "/tmp/never",
                        "--lam", "lots", "--learn-dir", str(learn_dir)], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "argument --lam: invalid float value: 'lots'" in p.stderr
    assert not Path("/tmp/never").exists()


def test_every_run_setting_is_a_cli_option_with_the_dataclass_default(tiny_runs, learn_dir, tmp_path):
    """`rl train`'s options are generated from TrainArgs: each field is there with its default,
    booleans as --x / --no-x, and what is given reaches the run's config."""
    from dataclasses import fields

    from extlearn.cli import build_parser
    from extlearn.cli.rl import train_args

    ns = build_parser().parse_args(["rl", "train", "--task", "4", "--out", "o", "--recipe", "bare"])
    recipe, args = train_args(ns)  # bare: no recipe's settings over the defaults
    assert recipe.name == "bare"
    for f in fields(TrainArgs):
        if f.name not in ("task", "out", "learn_dir"):
            assert getattr(args, f.name) == f.default, f.name
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--out", str(out),
                        "--steps", "64", "--eval-steps", "0", "--reward", "ext-learn",
                        "--align-model", str(tiny_runs["ext-learn"]), "--phi-floor", "0.6", "--full-window",
                        "--shaping", "kept", "--no-normalize-advantage",
                        "--learn-dir", str(learn_dir), "--json"], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert p.returncode == 0, p.stderr[-2000:]
    saved = json.loads((out / "config.json").read_text())["args"]
    assert saved["phi_floor"] == 0.6 and saved["full_window"] and saved["shaping"] == "kept"
    assert not saved["normalize_advantage"]
    ident = json.loads((out / "config.json").read_text())["identity"]
    assert ident["phi_floor"] == 0.6 and ident["normalize_advantage"] is False
    assert ident["zero_at_termination"] is False and "shaping" not in ident  # the kept form's old name: old run ids


def test_cli_trains_on_own_words(tiny_runs, learn_dir, tmp_path):
    """`rl train --text` shapes with the user's own instruction and records it; a kind that
    reads no instruction refuses it in one line."""
    words = "climb down the ladder, then jump over the skull"
    base = [sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--steps", "64", "--eval-steps", "0",
            "--learn-dir", str(learn_dir)]
    p = subprocess.run(base + ["--out", str(tmp_path / "own"), "--reward", "learn",
                               "--align-model", str(tiny_runs["learn"]), "--text", words],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    result = json.loads((tmp_path / "own" / "result.json").read_text())
    assert result["instruction_text"] == words and result["identity"]["text"] == words
    p = subprocess.run(base + ["--out", str(tmp_path / "bad"), "--text", words], cwd=ROOT, capture_output=True,
                       text=True)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == ["error: text: reward none reads no instruction"]
    # no --align-model: Ext-LEARN reads the default recipe's model, which ships with extlearn (named by
    # its pinned digest)
    from extlearn.align.shipped import MODEL_3

    p = subprocess.run(base + ["--out", str(tmp_path / "shipped"), "--reward", "ext-learn", "--text", words],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    config = json.loads((tmp_path / "shipped" / "config.json").read_text())
    assert config["identity"]["align_model"] == MODEL_3[1]
