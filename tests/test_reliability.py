"""One owner per folder, nothing deleted that is not ours, a grid that stops when told."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from packs import members, rewrite_packed, run_ids

from extlearn.common.archive import write_archive
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import exclusive

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.mark.unit
def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    lock = tmp_path / "run" / ".lock"
    with exclusive(lock, "run"):
        code = ("import sys; sys.path.insert(0, %r)\nfrom extlearn.common.fileio import exclusive\n"
                "from extlearn.common.errors import ExtlearnError\n"
                "try:\n    with exclusive(%r, 'run'): print('got it')\nexcept ExtlearnError as e: print(e)")
        out = subprocess.run([sys.executable, "-c", code % (str(ROOT), str(lock))], capture_output=True,
                             text=True).stdout
        assert out.strip() == f"run: in use by another extlearn process (pid {os.getpid()}); let it finish or stop it"
    with exclusive(lock, "run"):  # released with the block
        pass


def _rl(tmp_path, learn_dir, out, *extra):
    return [sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--out", str(out), "--steps", "2048",
            "--eval-steps", "0", "--learn-dir", str(learn_dir), *extra]


def test_two_identical_rl_runs_do_not_share_a_folder(tmp_path, learn_dir):
    out = tmp_path / "run"
    first = subprocess.Popen(_rl(tmp_path, learn_dir, out), cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "config.json").is_file():
        time.sleep(0.1)
    second = subprocess.run(_rl(tmp_path, learn_dir, out), cwd=ROOT, env=ENV, capture_output=True, text=True)
    first.wait(timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    assert second.returncode == 2 and second.stderr.strip().splitlines() == [
        f"error: {out}: in use by another extlearn process (pid {first.pid}); let it finish or stop it"]
    result = json.loads((out / "result.json").read_text())
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert result["episodes"] == len(lines), "one writer: every episode recorded once"


def test_nothing_that_is_not_ours_is_replaced(tmp_path, learn_dir, tiny_runs):
    """`data build --force` on someone's folder, `rl train` and `align train` on a folder that
    is not theirs, a grid in a foreign folder: one-line errors, the folders byte-for-byte kept."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    rl_run = tmp_path / "rl"
    rl_run.mkdir()
    (rl_run / "config.json").write_text(json.dumps({"version": 1, "identity": {"task": 4}, "args": {}}))
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    demo = ROOT / ".." / "shared" / "data" / "atari-demo" / "MontezumaRevenge.demo"
    spec = tmp_path / "g.toml"
    spec.write_text(f'tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\nlearn_dir = "{learn_dir}"\n')
    cases = [
        (["data", "build", "--demo", str(demo), "--out", str(mine), "--force", "--demo-frames", "400"],
         "not an extlearn data set and not empty"),
        (["rl", "train", "--task", "4", "--out", str(mine), "--steps", "64", "--learn-dir", str(learn_dir)],
         "not a PPO run and not empty"),
        (["align", "train", "--data", str(tmp_path / "nope"), "--out", str(rl_run)], "not a data-set folder"),
        (["experiments", "run", str(spec), "--out", str(mine)], "not a grid and not empty"),
    ]
    for args, message in cases:
        p = subprocess.run([sys.executable, "-m", "extlearn", *args], cwd=ROOT, env=ENV, capture_output=True, text=True)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and message in lines[0], (args, p.stderr[-1500:])
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and p != spec} == before


def test_align_train_refuses_a_ppo_run_folder(tmp_path):
    from extlearn.align.config import TrainConfig
    from extlearn.align.train import train
    from extlearn.data.build import BuildConfig, build

    demo = ROOT / ".." / "shared" / "data" / "atari-demo" / "MontezumaRevenge.demo"
    build(demo, tmp_path / "ds", BuildConfig(explore=0, explore_train=0, demo_frames=400), log=lambda m: None)
    rl_run = tmp_path / "rl"
    rl_run.mkdir()
    config = json.dumps({"version": 1, "identity": {"task": 4}, "args": {}})
    (rl_run / "config.json").write_text(config)
    with pytest.raises(ExtlearnError, match="not an alignment run and not empty"):
        train(tmp_path / "ds", rl_run, TrainConfig(model="learn", epochs=1), log=lambda m: None)
    assert ((rl_run / "config.json").read_text() == config
            and sorted(p.name for p in rl_run.iterdir()) == ["config.json"])


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


def _foreground_sigint():
    """Ctrl-C as a grid run from a terminal gets it. A test run started in the background
    (`pytest &`, `nohup … &`: CI runs often are) has SIGINT ignored, as a shell without job
    control sets for background commands; the grid would inherit that and ignore the test's
    SIGINT (this test's failures in clean-clone CI runs started that way)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("how", ["sigint", "sigint-paused-worker", "sigkill"])
def test_a_stopped_grid_leaves_no_worker_and_resumes(tmp_path, learn_dir, how):
    spec = tmp_path / "g.toml"
    spec.write_text(f'tasks = [4, 6]\nrewards = ["none"]\nseeds = [0]\nsteps = 100000\neval_steps = 0\n'
                    f'preset = "default"\nlearn_dir = "{learn_dir}"\n')
    grid = tmp_path / "grid"
    log = (tmp_path / "log").open("w+")  # a file, not a pipe: nobody reads it while the grid runs
    proc = subprocess.Popen([sys.executable, "-m", "extlearn", "experiments", "run", str(spec), "--out", str(grid),
                             "--workers", "2", "--no-report"], cwd=ROOT, env=ENV, stdout=log, stderr=log,
                            preexec_fn=_foreground_sigint)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(grid.glob("runs/*/config.json"))) < 2:
        time.sleep(0.2)
    assert len(list(grid.glob("runs/*/config.json"))) == 2, (tmp_path / "log").read_text()[-2000:]
    workers = _children(proc.pid)
    assert workers
    if how == "sigint-paused-worker":  # kill -STOP on a worker, then Ctrl-C on the grid
        for w in workers:
            if "spawn_main" in Path(f"/proc/{w}/cmdline").read_text():  # the pool's, not its resource tracker
                os.kill(w, signal.SIGSTOP)
    t = time.time()
    proc.send_signal(signal.SIGKILL if how == "sigkill" else signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        for w in [proc.pid, *workers]:
            os.kill(w, signal.SIGCONT)
        proc.kill()
        raise AssertionError(f"the grid did not stop within 30 s of {how}:\n"
                             f"{(tmp_path / 'log').read_text()[-2000:]}") from None
    stopped = time.time() - t
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "a pool worker outlived its grid"
    if how != "sigkill":
        assert stopped < 10 and proc.returncode == 130
    assert not list(grid.glob("runs/*/result.json"))
    spec.write_text(spec.read_text())  # same spec: the grid resumes (its runs from their checkpoints, if any)
    from extlearn.experiments.runner import prepare_grid
    from extlearn.experiments.spec import load_spec

    assert len(prepare_grid(load_spec(spec), grid)) == 2


DEMO = ROOT / ".." / "shared" / "data" / "atari-demo" / "MontezumaRevenge.demo"


@pytest.fixture(scope="module")
def bad_input_world(tmp_path_factory, learn_dir, tiny_runs):
    """Inputs for the bad-input corpus: a tiny data set, the tiny alignment runs, odd files."""
    from extlearn.data.build import BuildConfig, build

    root = tmp_path_factory.mktemp("world")
    build(DEMO, root / "ds", BuildConfig(explore=0, explore_train=0, demo_frames=400), log=lambda m: None)
    files = root / "files"
    files.mkdir()
    (files / "empty.toml").write_text("")
    (files / "broken.toml").write_text("tasks = [4\n")
    (files / "bool.toml").write_text(f'tasks = [true]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\n'
                                     f'learn_dir = "{learn_dir}"\n')
    (files / "huge.toml").write_text(f'tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = {10**12}\n'
                                     f'learn_dir = "{learn_dir}"\n')
    (files / "twice.toml").write_text(f'tasks = [4, 4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\n'
                                      f'learn_dir = "{learn_dir}"\n')
    (files / "pairs.bin").write_bytes(b"\xff\xfe garbage\n")
    (files / "pairs_range.jsonl").write_text('{"start_frame": -4, "text": "go"}\n')
    (files / "pairs_shape.jsonl").write_text('{"frame": 0}\n')
    (files / "pairs_null.jsonl").write_text('{"start_frame": 0, "text": null}\n')
    (files / "pairs_float.jsonl").write_text('{"start_frame": 3.5, "text": "go left"}\n')
    (files / "pairs_long.jsonl").write_text(json.dumps({"start_frame": 0, "text": "go " * 400}) + "\n")
    (files / "a_file").write_text("x")
    (files / "not_json").mkdir()
    (files / "not_json" / "config.json").write_text("{nope")
    # Alignment runs changed by hand: a config without a key, sizes that build no model, NaN weights.
    import shutil

    import torch
    from safetensors.torch import load_file, save_file

    def run_variant(name, kind, change=None, weights=None):
        shutil.copytree(tiny_runs[kind], files / name)
        cfg = json.loads((files / name / "config.json").read_text())
        if change:
            change(cfg)
        (files / name / "config.json").write_text(json.dumps(cfg))
        if weights:
            w = load_file(str(files / name / "best.safetensors"))
            save_file(weights(w), str(files / name / "best.safetensors"))

    run_variant("run_no_enc", "learn", lambda c: c.pop("encoders"))
    run_variant("run_enc_list", "learn", lambda c: c.update(encoders=["none"]))
    run_variant("run_model_list", "learn", lambda c: c.update(model=["learn"]))
    run_variant("run_tc_extra", "learn", lambda c: c["train_config"].update(bogus=1))
    run_variant("run_width_neg", "learn", lambda c: c["model_config"].update(width=-4))
    run_variant("run_dropout_big", "learn", lambda c: c["model_config"].update(dropout=5.0))
    run_variant("run_heads3", "ext-learn", lambda c: c["model_config"].update(heads=3))
    run_variant("run_nan", "learn", weights=lambda w: {k: torch.full_like(v, float("nan")) for k, v in w.items()})
    for name, cal in (("run_temp_neg", {"temperature": -1.0, "fit_to": "sha256:0"}),
                      ("run_temp_stale", {"temperature": 2.0, "fit_to": "sha256:0123456789abcdef"}),
                      ("run_iso_falling", {"method": "isotonic", "knots": [0.0, 1.0], "values": [1.0, 0.0],
                                           "fit_to": "sha256:0"})):
        run_variant(name, "learn")
        (files / name / "calibration.json").write_text(json.dumps(cal))
    # A real packed grid (the tuning grid's ExtOnly runs), and copies of it damaged by hand.
    good = files / "grid_good"
    shutil.copytree(ROOT / "results" / "tune-50k" / "preset4ep", good)
    run0 = run_ids(good)[0]  # a member of the pack's runs.zip, read through runs/<id>

    def grid_variant(name, edit):
        shutil.copytree(good, files / name)
        edit(files / name / "runs" / run0)

    def edit_json(change):
        return lambda path: rewrite_packed(path, change)

    def edit_bytes(change):
        def edit(path):
            held = members(path.parents[1] / "runs.zip")
            held[f"{path.name}.json"] = change(held[f"{path.name}.json"])
            write_archive(path.parents[1] / "runs.zip", held)
        return edit

    def edit_grid_json(change):
        def edit(path):
            path = path.parents[1] / "grid.json"
            path.write_text(json.dumps(change(json.loads(path.read_text()))))
        return edit

    grid_variant("grid_gj_list", lambda p: (p.parents[1] / "grid.json").write_text("[1]"))
    grid_variant("grid_gj_nospec", edit_grid_json(lambda o: {"digest": o["digest"]}))
    grid_variant("grid_gj_specstr", edit_grid_json(lambda o: {"digest": o["digest"], "spec": "s"}))
    grid_variant("grid_gj_latin1", lambda p: (p.parents[1] / "grid.json").write_bytes(b'{"spec": "\xe9"}'))
    grid_variant("grid_res_noauc", edit_json(lambda o: {k: v for k, v in o.items() if k != "auc"}))
    grid_variant("grid_res_aucstr", edit_json(lambda o: {**o, "auc": "high"}))
    grid_variant("grid_res_aucneg", edit_json(lambda o: {**o, "auc": -5}))
    grid_variant("grid_res_reward", edit_json(lambda o: {**o, "identity": {**o["identity"], "reward": "bogus"}}))
    grid_variant("grid_res_identlist", edit_json(lambda o: {**o, "identity": [1]}))
    grid_variant("grid_res_nan", edit_bytes(lambda data: data.replace(b'"auc":', b'"auc": NaN, "was":', 1)))
    grid_variant("grid_episodes_bad", edit_json(lambda o: {**o, "records": {**o["records"], "step": ["x"] * len(
        o["records"]["step"])}}))
    grid_variant("grid_episodes_bin", lambda p: (p.parents[1] / "runs.zip").write_bytes(b"\xff\xfe not a zip"))
    spec = f'rewards = ["none"]\nseeds = [0]\nsteps = 64\nlearn_dir = "{learn_dir}"\n'
    for name, body in (("learn_dir_num", 'tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\nlearn_dir = 5\n'),
                       ("am_num", f"tasks = [4]\n{spec}[align_models]\nlearn = 5\n"),
                       ("am_unknown", f'tasks = [4]\n{spec}[align_models]\nbogus = "x"\n'),
                       ("task_nested", f"tasks = [[4]]\n{spec}"), ("name_num", f"name = 5\ntasks = [4]\n{spec}"),
                       ("instr_float", f"tasks = [4]\ninstructions = [1.0]\n{spec}"),
                       ("text_no_language", f'tasks = [4]\ntext = "go left"\n{spec}'),
                       ("floor_neg", f"tasks = [4]\nphi_floor = -0.5\n{spec}"),
                       ("learn_dir_missing", f'tasks = [4]\n{spec.replace(str(learn_dir), str(files / "nowhere"))}'),
                       ("am_missing",
                        f'tasks = [4]\n{spec.replace("none", "learn")}[align_models]\nlearn = "nowhere"\n'),
                       ("am_wrong_kind", f'tasks = [4]\n{spec.replace("none", "ext-learn")}[align_models]\n'
                                         f'ext-learn = "{tiny_runs["learn"]}"\n')):
        (files / f"{name}.toml").write_text(body)
    (files / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')
    ppo_neg = files / "ppo_state_neg"  # a PPO run whose checkpoint says it is at step -100
    subprocess.run([sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--out", str(ppo_neg), "--steps",
                    "1024", "--checkpoint-every", "512", "--eval-steps", "0", "--learn-dir", str(learn_dir)], cwd=ROOT,
                   env=ENV, check=True, capture_output=True)
    (ppo_neg / "result.json").unlink()
    (ppo_neg / "checkpoint" / "state.json").write_text('{"steps": -100, "episodes": -1}')
    return {"root": root, "ds": root / "ds", "files": files, "learn": learn_dir, "ext": tiny_runs["ext-learn"],
            "lrn": tiny_runs["learn"]}


def _corpus(w) -> list[tuple[list[str], str]]:
    L, f, ds, out = str(w["learn"]), w["files"], str(w["ds"]), w["root"] / "out"
    rl = ["rl", "train", "--task", "4", "--learn-dir", L, "--steps", "64"]
    lrn = ["--reward", "learn", "--align-model", str(w["lrn"])]
    trace = ["shaping", "trace", "--align-model", str(w["lrn"]), "--task", "4", "--learn-dir", L]
    at = ["align", "train", "--data", ds]
    build = ["data", "build", "--demo", str(DEMO)]
    demo = ["demo", "--demo", str(DEMO), "--learn-dir", L, "--out", str(out / "demo")]
    return [
        (["tasks", "list", "--learn-dir", str(f / "nowhere")], "not a directory"),
        (["tasks", "show", "99", "--out", str(out / "x.png"), "--learn-dir", L], "unknown task"),
        (["tasks", "show", "4", "--out", str(out / "x.jpg"), "--learn-dir", L], ".png"),
        (["tasks", "show", "4", "--out", "/proc/x.png", "--learn-dir", L], "cannot write"),
        (["tasks", "gallery", "--out", str(f / "a_file" / "x.png"), "--learn-dir", L], "cannot write"),
        (["tasks", "verify", "--task", "0", "--learn-dir", L], "unknown task"),
        (["tasks", "solve", "--task", "4", "--seconds", "-1", "--learn-dir", L, "--solutions", str(out / "s")],
         "--seconds"),
        (["tasks", "solve", "--task", "4", "--seconds", "nan", "--learn-dir", L, "--solutions", str(out / "s")],
         "--seconds"),
        (["tasks", "solve", "--task", "4", "--seconds", "1", "--learn-dir", L, "--solutions", str(f / "a_file")],
         "a file, not a folder of solutions"),
        (["tasks", "list", "--instructions", str(f / "pairs.bin"), "--learn-dir", L], "pairs.bin"),
        (build + ["--out", str(out / "d1"), "--demo-frames", "50"], "--demo-frames 50"),
        (build + ["--out", str(out / "d2"), "--explore", "-5"], "--explore -5"),
        (build + ["--out", str(out / "d3"), "--human-descriptions", "0"], "--human-descriptions 0"),
        (build + ["--out", str(f / "a_file")], "a file, not a folder"),
        (["data", "build", "--demo", str(f / "a_file"), "--out", str(out / "d4")], "a_file"),
        (["data", "build", "--demo", str(f / "nowhere.demo"), "--out", str(out / "d5")], "no such file"),
        (build + ["--out", ds, "--demo-frames", "400"], "already exists"),
        (build + ["--out", str(w["ds"] / "inner"), "--demo-frames", "400"], "inside the data set"),
        (["data", "stats", str(f / "nowhere")], "not a data-set folder"),
        (["data", "stats", str(f)], "missing card"),
        (["data", "sheet", ds, "--out", str(out / "s.png"), "-n", "0"], "-n 0"),
        (["data", "sheet", ds, "--out", str(out / "s.png"), "--clip", "999999"], "--clip 999999"),
        (["data", "sheet", ds, "--out", str(out / "s.png"), "--clip", "-1"], "--clip -1"),
        (["data", "sheet", ds, "--out", str(out / "s.png"), "--clip", "0", "0"], "names a clip twice"),
        (["align", "features", "--data", ds, "--image-encoder", "agent-track,agent-track"], "names an encoder twice"),
        (rl + ["--out", str(out / "r16"), "--align-model", str(w["lrn"])], "reward none reads no alignment run"),
        (["align", "features", "--data", str(f / "nowhere")], "not a data-set folder"),
        (["align", "features", "--data", ds, "--workers", "0"], "--workers 0"),
        (["align", "features", "--data", ds, "--image-encoder", "resnet-50"], "resnet-50"),
        (at + ["--out", str(out / "a1"), "--epochs", "0"], "--epochs 0"),
        (at + ["--out", str(out / "a2"), "--lr", "nan"], "lr must be a finite number"),
        (at + ["--out", str(out / "a3"), "--lr", "inf"], "lr must be a finite number"),
        (at + ["--out", str(out / "a4"), "--batch", "0"], "--batch 0"),
        (at + ["--out", str(out / "a5"), "--train-clips", "1"], "--train-clips 1"),
        (at + ["--out", str(out / "a6"), "--seed", "-1"], "--seed -1"),
        (at + ["--out", str(out / "a7"), "--set", "width=abc"], "width='abc': expected int"),
        (at + ["--out", str(out / "a8"), "--model", "learn", "--loss", "bce+nce"], "contrastive"),
        (at + ["--out", str(f / "not_json")], "not valid JSON"),
        (["align", "eval", str(f / "nowhere")], "not a run folder"),
        (["align", "eval", str(f / "not_json")], "not valid JSON"),
        (["align", "eval", str(w["lrn"]), "--reliability", str(out / "rel.txt")], "expected a .png file name"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs.bin")], "not UTF-8"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "nowhere.jsonl")], "no such file"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs_range.jsonl")], "outside"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs_shape.jsonl")], "expected"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs_null.jsonl")],
         "pairs_null.jsonl:1: text: expected words, not None"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs_float.jsonl")], "an integer"),
        (["align", "score", str(w["lrn"]), "--demo", str(DEMO), "--pairs", str(f / "pairs_long.jsonl")], "at most 500"),
        (rl + ["--out", str(out / "r1"), "--steps", "0"], "--steps 0"),
        (rl + ["--out", str(out / "r2"), "--seed", "-1"], "--seed -1"),
        (rl + ["--out", str(out / "r3"), "--lam", "nan"], "lam must be a finite number"),
        (rl + ["--out", str(out / "r4"), "--steps", str(10**20)], "1..1,000,000,000"),
        (rl + ["--out", str(out / "r5"), "--reward", "learn"], "needs an alignment run"),
        (rl + ["--out", str(out / "r6"), "--reward", "ext-learn", "--align-model", str(w["lrn"])],
         "a 'learn' alignment run"),
        (rl + ["--out", str(out / "r7"), "--phi-floor", "1.5"] + lrn, "[0, 1)"),
        (rl + ["--out", str(out / "r8"), "--eval-steps", "-3"], "--eval-steps -3"),
        (rl + ["--out", str(f / "a_file")], "a_file"),
        (rl + ["--out", str(out / "r9"), "--checkpoint-every", "0"], "--checkpoint-every 0"),
        (rl + ["--out", str(out / "r10"), "--text", "x" * 600] + lrn, "at most 500"),
        (rl + ["--out", str(out / "r11"), "--text", "go left"], "reads no instruction"),
        (rl + ["--out", str(out / "r12"), "--instruction", "4"], "invalid choice: 4"),
        (rl + ["--out", str(out / "r13"), "--task", "16"], "unknown task"),
        (rl + ["--out", str(out / "r14"), "--align-model", str(f / "not_json")] + lrn[:2], "not valid JSON"),
        (trace + ["--out", str(out / "t.jpg")], ".png"),
        (["shaping", "trace", "--align-model", str(f / "nowhere"), "--task", "4", "--out", str(out / "t.png"),
          "--learn-dir", L], "not a run folder"),
        (trace + ["--out", str(out / "t.png"), "--random-steps", "-1"], "--random-steps -1"),
        (trace + ["--out", str(out / "t.png"), "--phi-scale", "odd"], "argument --phi-scale: invalid choice: 'odd'"),
        (trace + ["--out", str(out / "t.png"), "--text", " "], "expected words"),
        (["experiments", "run", str(f / "empty.toml"), "--out", str(out / "g1")], "missing key"),
        (["experiments", "run", str(f / "broken.toml"), "--out", str(out / "g2")], "not valid TOML"),
        (["experiments", "run", str(f / "nowhere.toml"), "--out", str(out / "g3")], "no such grid spec"),
        (["experiments", "run", str(f / "bool.toml"), "--out", str(out / "g4")], "integers only"),
        (["experiments", "run", str(f / "huge.toml"), "--out", str(out / "g5")], "1..1,000,000,000"),
        (["experiments", "run", str(f / "twice.toml"), "--out", str(out / "g6")], "twice"),
        (["experiments", "run", str(f / "empty.toml"), "--out", str(out / "g7"), "--workers", "-2"], "--workers -2"),
        (["experiments", "report", str(f / "nowhere")], "not a grid folder"),
        *[(["experiments", "report", str(f / f"grid_{name}"), "--json"], needle) for name, needle in (
            ("gj_list", "expected a JSON object"), ("gj_nospec", "no 'spec'"), ("gj_specstr", "spec = 's'"),
            ("gj_latin1", "unreadable"), ("res_noauc", "no 'auc'"), ("res_aucstr", "auc = 'high'"),
            ("res_aucneg", "auc = -5"), ("res_reward", "identity reward 'bogus'"), ("res_identlist", "identity = [1]"),
            ("res_nan", "auc = nan"), ("episodes_bad", "step = 'x'"), ("episodes_bin", "not a zip archive"))],
        (["experiments", "pack", str(f / "grid_res_noauc"), "--out", str(out / "p2")], "no 'auc'"),
        *[(["experiments", "run", str(f / f"{name}.toml"), "--out", str(out / f"g-{name}")], needle)
          for name, needle in (
            ("learn_dir_num", "learn_dir = 5: expected a string"), ("am_num", "(a string)"),
            ("am_unknown", "align_models.bogus"), ("task_nested", "integers only"), ("name_num", "name = 5"),
            ("instr_float", "integers only"), ("text_no_language", "reads an instruction"), ("floor_neg", "[0, 1)"),
            ("learn_dir_missing", "no game_state_ckpts"), ("am_missing", "not a run folder"),
            ("am_wrong_kind", "is a learn run, not ext-learn"), ("latin1", "not UTF-8"))],
        *[(["align", "eval", str(f / name), "--json"], needle) for name, needle in (
            ("run_no_enc", "no 'encoders'"), ("run_enc_list", "encoders = ['none']"),
            ("run_model_list", "unknown model"),
            ("run_tc_extra", "bogus"), ("run_width_neg", "width = -4"), ("run_dropout_big", "dropout = 5.0"),
            ("run_nan", "NaN or infinite weights"), ("run_temp_neg", "temperature -1.0: expected a positive"),
            ("run_temp_stale", "fit to model sha256:0123456789abcdef, not this run's weights"),
            ("run_iso_falling", "knots / values: expected two lists"))],
        (["align", "calibrate", str(f / "nowhere")], "not a run folder"),
        (["align", "calibrate", str(w["lrn"]), "--pairs", "5"], "--pairs 5"),
        (["align", "calibrate", str(w["lrn"]), "--method", "platt"], "invalid choice: 'platt'"),
        (["align", "score", str(f / "run_heads3"), "--demo", str(DEMO), "--pairs", str(f / "pairs_range.jsonl")],
         "does not build the ext-learn model"),
        (rl + ["--out", str(out / "r15"), "--reward", "learn", "--align-model", str(f / "run_nan")], "NaN"),
        (rl[:4] + ["--out", str(f / "ppo_state_neg"), "--steps", "1024", "--checkpoint-every", "512",
                   "--eval-steps", "0", "--learn-dir", L], "damaged checkpoint"),
        (rl + ["--out", ""], "--out: expected a path"),
        (["experiments", "run", str(f / "twice.toml"), "--out", ""], "--out: expected a path"),
        (demo[:-2] + ["--out", ds], "not a demo's and not empty"),
        (trace + ["--out", str(out / "t.png"), "--lam", "-5"], "--lam -5"),
        (at + ["--out", str(out / "a9"), "--seed", str(10**30)], "0..4,294,967,295"),
        (["experiments", "pack", str(f / "nowhere"), "--out", str(out / "p")], "not a grid folder"),
        (demo + ["--steps", "-5"], "--steps -5"),
        (demo + ["--tasks", "99"], "--tasks"),
        (demo + ["--epochs", "0"], "--epochs 0"),
        (["demo", "--demo", str(f / "nowhere.demo"), "--learn-dir", L, "--out", str(out / "d")], "no such file"),
    ]


def _snapshot(root: Path) -> dict:  # lock files hold the pid of their last holder: ours, not the input
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file() and "out" not in p.relative_to(root).parts[:1]
            and p.name != ".lock"}


# slow: about 60 command-line processes, 905 s of a 73-min suite (measured beside a grid, 2026-12-16);
# test_hostile.py checks the same promises in-process in the default run
@pytest.mark.slow
def test_bad_input_corpus_gets_one_line_each_and_changes_nothing(bad_input_world, tiny_runs):
    """Each bad input of every command: exit 2, one line `error: …` naming what is wrong, no
    traceback, within seconds (before any long work), and the inputs byte-for-byte unchanged."""
    w = bad_input_world
    cases = _corpus(w)
    assert len(cases) >= 60
    before = {**_snapshot(w["root"]), **_snapshot(tiny_runs["ext-learn"].parent)}
    failures = []
    for args, needle in cases:
        t = time.time()
        p = subprocess.run([sys.executable, "-m", "extlearn", *args], cwd=ROOT, env=ENV, capture_output=True, text=True,
                           timeout=120)
        lines = p.stderr.strip().splitlines()
        ok = (p.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
              and "Traceback" not in p.stderr and time.time() - t < 60)
        if not ok:
            failures.append((" ".join(args)[-120:], p.returncode, p.stderr.strip()[-300:]))
    for f in failures:
        print("FAIL", *f, sep=" | ")
    assert not failures, failures
    after = {**_snapshot(w["root"]), **_snapshot(tiny_runs["ext-learn"].parent)}
    assert after == before, "an input changed"


def test_a_damaged_feature_cache_is_built_again(bad_input_world, tmp_path):
    """A truncated cached array is not a traceback: a build rebuilds it; a read-only use says
    the one command that does."""
    import shutil

    from extlearn.data.store import load_dataset
    from extlearn.encoders.cache import frame_features

    shutil.copytree(bad_input_world["ds"], tmp_path / "ds")
    ds = load_dataset(tmp_path / "ds")
    first, name = frame_features(ds, "agent-track", workers=1)
    first = np.array(first)
    path = next((tmp_path / "ds" / "features").glob("*agent-track*")) / "frames.npy"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ExtlearnError, match="or damaged ones .run `extlearn align features"):
        frame_features(ds, "agent-track", build=False)
    again, _ = frame_features(ds, "agent-track", workers=1)
    np.testing.assert_array_equal(np.array(again), first)



def test_a_damaged_ppo_checkpoint_on_resume_is_one_line_that_says_what_to_do(tmp_path, learn_dir):
    """Checkpoints are written atomically, so a damaged one was damaged from outside: the
    re-run names the folder and how to start again, and touches nothing."""
    ppo = tmp_path / "ppo"
    cmd = _rl(tmp_path, learn_dir, ppo, "--checkpoint-every", "1024")
    assert subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, timeout=600).returncode == 0
    (ppo / "result.json").unlink()  # as if killed after its last checkpoint
    policy = ppo / "checkpoint" / "policy.safetensors"
    policy.write_bytes(policy.read_bytes()[:1000])
    before = {p: p.read_bytes() for p in ppo.rglob("*") if p.is_file() and p.name != ".lock"}
    p = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr[-1500:]
    assert lines[0].startswith(f"error: {ppo / 'checkpoint'}: damaged checkpoint (")
    assert lines[0].endswith("delete that folder to train this run again from step 0")
    assert {p: p.read_bytes() for p in ppo.rglob("*") if p.is_file() and p.name != ".lock"} == before
