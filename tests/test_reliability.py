"""One owner per folder, nothing deleted that is not ours, a grid that stops when told."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from extlearn.errors import ExtlearnError
from extlearn.fileio import exclusive

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.mark.unit
def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    lock = tmp_path / "run" / ".lock"
    with exclusive(lock, "run"):
        code = ("import sys; sys.path.insert(0, %r)\nfrom extlearn.fileio import exclusive\nfrom extlearn.errors import "
                "ExtlearnError\ntry:\n    with exclusive(%r, 'run'): print('got it')\nexcept ExtlearnError as e: print(e)")
        out = subprocess.run([sys.executable, "-c", code % (str(ROOT), str(lock))], capture_output=True, text=True).stdout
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
    assert (rl_run / "config.json").read_text() == config and sorted(p.name for p in rl_run.iterdir()) == ["config.json"]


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


@pytest.mark.parametrize("how", ["sigint", "sigkill"])
def test_a_stopped_grid_leaves_no_worker_and_resumes(tmp_path, learn_dir, how):
    spec = tmp_path / "g.toml"
    spec.write_text(f'tasks = [4, 6]\nrewards = ["none"]\nseeds = [0]\nsteps = 100000\neval_steps = 0\n'
                    f'preset = "default"\nlearn_dir = "{learn_dir}"\n')
    grid = tmp_path / "grid"
    proc = subprocess.Popen([sys.executable, "-m", "extlearn", "experiments", "run", str(spec), "--out", str(grid),
                             "--workers", "2", "--no-report"], cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(grid.glob("runs/*/config.json"))) < 2:
        time.sleep(0.2)
    assert len(list(grid.glob("runs/*/config.json"))) == 2, proc.stderr.read().decode()[-2000:] if proc.poll() else ""
    workers = _children(proc.pid)
    assert workers
    t = time.time()
    proc.send_signal(signal.SIGINT if how == "sigint" else signal.SIGKILL)
    proc.wait(timeout=30)
    stopped = time.time() - t
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "a pool worker outlived its grid"
    if how == "sigint":
        assert stopped < 10 and proc.returncode == 130
    assert not list(grid.glob("runs/*/result.json"))
    spec.write_text(spec.read_text())  # same spec: the grid resumes (its runs from their checkpoints, if any)
    from extlearn.experiments.runner import prepare_grid
    from extlearn.experiments.spec import load_spec

    assert len(prepare_grid(load_spec(spec), grid)) == 2
