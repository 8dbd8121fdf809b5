"""Hostile input, round three (issue 45): no silent fallback on a file that is not a regular one,
limits checked before the work, and options given twice. Each case as in ``test_hostile.py``:
exit 2, one line naming the file or flag, nothing of the input changed, never main()'s
last-resort net ("unexpected"). The CLI cases run from a temporary current folder with relative
paths, as the README shows the commands."""

import json
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED
from test_hostile import refused, snapshot

from extlearn.cli import main
from extlearn.common.errors import ExtlearnError

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"
NOT_REGULAR = ("dev-zero", "fifo", "folder")


def make_not_regular(path: Path, how: str) -> None:
    """``path`` replaced by something that exists but is not a regular file."""
    if path.exists() or path.is_symlink():
        path.unlink()
    if how == "dev-zero":
        path.symlink_to("/dev/zero")
    elif how == "fifo":
        os.mkfifo(path)  # opened, it would block for ever
    else:
        path.mkdir()


def usage_refused(capsys, argv, names: str) -> str:
    """An argparse refusal: exit 2 (SystemExit, before any command runs), one stderr line."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1, err
    assert names in err[0] and "unexpected" not in err[0], err[0]
    return err[0]


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A temporary current folder: the commands are given relative paths."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("EXTLEARN_LEARN_DIR", raising=False)
    return tmp_path


# -- no silent fallback: files that exist but are not regular ---------------------------------------

@pytest.mark.parametrize("how", NOT_REGULAR)
def test_a_calibration_that_is_not_a_file_is_refused_not_skipped(tiny_runs, here, learn_dir, capsys, how):
    """A skipped calibration.json is the uncalibrated model: another reward, without a word."""
    shutil.copytree(tiny_runs["ext-learn"], "run")
    make_not_regular(Path("run/calibration.json"), how)
    (here / "pairs.jsonl").write_text('{"start_frame": 0, "text": "go left"}\n')
    refused(capsys, ["align", "score", "run", "--demo", str(DEMO), "--pairs", "pairs.jsonl"], "run",
            names="run/calibration.json: not a regular file")
    refused(capsys, ["rl", "train", "--task", "4", "--reward", "ext-learn", "--align-model", "run", "--steps", "64",
                     "--learn-dir", str(learn_dir), "--out", "ppo"], "run",
            names="run/calibration.json: not a regular file")
    assert not Path("ppo").exists()


def test_calibrate_never_replaces_a_calibration_that_is_not_a_file(tiny_runs, here, capsys):
    shutil.copytree(tiny_runs["learn"], "run")
    Path("run/state.json").write_text(json.dumps({"done": True}))
    make_not_regular(Path("run/calibration.json"), "dev-zero")
    refused(capsys, ["align", "calibrate", "run"], "run", names="run/calibration.json: not a regular file")
    assert os.readlink("run/calibration.json") == "/dev/zero"


@pytest.mark.parametrize("how", NOT_REGULAR)
def test_an_alignment_state_that_is_not_a_file_is_refused_not_trained_over(tiny_runs, tmp_path, how):
    """Taken for a fresh run, the state would be replaced after the first epoch."""
    import torch

    from extlearn.align.checkpoint import build_model, read_config
    from extlearn.align.train import _resume

    run = tmp_path / "run"
    shutil.copytree(tiny_runs["learn"], run)
    make_not_regular(run / "state.json", how)
    config = read_config(run)
    model = build_model(config)
    before = snapshot(run)
    with pytest.raises(ExtlearnError, match="state.json: not a regular file"):
        _resume(run, model, torch.optim.AdamW(model.parameters()), config, print)
    assert snapshot(run) == before


def _run_folder(folder: Path, learn_dir) -> list[str]:
    """A PPO run folder with its config (as `rl train` writes it first) and the command that
    resumes it."""
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.records import RESULT_VERSION

    args = TrainArgs(task=4, out=str(folder), steps=64, eval_steps=0, preset="fast", learn_dir=str(learn_dir))
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"version": RESULT_VERSION, "identity": args.identity(),
                                                    "args": asdict(args)}))
    return ["rl", "train", "--task", "4", "--steps", "64", "--eval-steps", "0", "--preset", "fast",
            "--learn-dir", str(learn_dir), "--out", str(folder)]


@pytest.mark.parametrize("how", NOT_REGULAR)
def test_a_result_that_is_not_a_file_is_refused_not_trained_over(here, learn_dir, capsys, how):
    argv = _run_folder(Path("run"), learn_dir)
    make_not_regular(Path("run/result.json"), how)
    refused(capsys, argv, "run", names="run/result.json: not a regular file")


def test_a_grid_run_whose_result_is_not_a_file_is_refused_not_retrained(here, learn_dir, capsys):
    from extlearn.experiments.runner import prepare_grid
    from extlearn.experiments.spec import load_spec, run_id

    Path("s.toml").write_text(f'tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\npreset = "fast"\n'
                              f'eval_steps = 0\nlearn_dir = "{learn_dir}"\n')
    spec = load_spec("s.toml")
    prepare_grid(spec, "g")  # grid.json, as a first start writes it
    run = Path("g/runs") / run_id(spec.runs()[0])
    _run_folder(run, learn_dir)
    make_not_regular(run / "result.json", "dev-zero")
    refused(capsys, ["experiments", "run", "s.toml", "--out", "g"], "g", names=f"{run}/result.json: not a regular file")
    assert os.readlink(run / "result.json") == "/dev/zero"


def test_a_solution_that_is_not_a_file_is_named_not_counted_unsolved(here, learn_dir, capsys):
    Path("sols").mkdir()
    make_not_regular(Path("sols/task_04.json"), "dev-zero")
    refused(capsys, ["tasks", "verify", "--task", "4", "--solutions", "sols", "--learn-dir", str(learn_dir)], "sols",
            names="sols/task_04.json: not a regular file")


@pytest.mark.parametrize("how", ["dev-zero", "fifo"])
def test_a_feature_cache_array_that_is_not_a_file_is_refused_not_rebuilt(tmp_path, how):
    """A damaged cache is built again; a link or FIFO in it is named, never replaced."""
    from extlearn.encoders.cache import frame_features

    class Data:  # what the cache reads of a data set
        path, card = tmp_path / "ds", {"created": "2026-12-24"}

        def __len__(self):
            return 6

    from extlearn.encoders.registry import make_image_encoder

    ds = Data()
    folder = ds.path / "features" / make_image_encoder("agent-track").name
    folder.mkdir(parents=True)
    (folder / "meta.json").write_text(json.dumps({"encoder": "agent-track", "dataset_created": "2026-12-24",
                                                  "rows": 6}))
    make_not_regular(folder / "frames.npy", how)
    before = snapshot(ds.path)
    for build in (False, True):
        with pytest.raises(ExtlearnError, match="frames.npy: not a regular file"):
            frame_features(ds, "agent-track", workers=1, build=build)
    assert snapshot(ds.path) == before


# -- limits before the work ---------------------------------------------------------------------------

def _claims(path: Path, shape, descr: str = "|u1", data: bytes = b"") -> None:
    """A .npy file whose header declares ``shape`` of ``descr``, followed by ``data``."""
    from numpy.lib import format as npy

    with open(path, "wb") as f:
        npy.write_array_header_1_0(f, {"descr": descr, "fortran_order": False, "shape": shape})
        f.write(data)


@pytest.fixture
def bombed_learn(here, learn_dir):
    """LEARN's folder, relative to the current one, whose start state of tasks 4 and 5 declares
    100 GB in its header (the RAM bytes after it are the real file's: 1,037)."""
    ckpts = Path("learn/game_state_ckpts")
    shutil.copytree(learn_dir / "game_state_ckpts", ckpts)
    ckpts.chmod(0o755)
    (Path("learn") / "test_lang_data.pkl").symlink_to(learn_dir / "test_lang_data.pkl")
    f = ckpts / "ckpt-4-5.npy"
    data = np.load(f).tobytes()
    f.chmod(0o644)
    _claims(f, (10**11,), data=data)
    return f


@pytest.mark.parametrize("command", ["tasks show", "tasks verify", "rl train", "shaping diagnose", "experiments run"])
def test_a_start_state_whose_header_claims_100_gb_is_one_line(bombed_learn, capsys, command):
    argv = {"tasks show": ["tasks", "show", "4", "--out", "t.png", "--learn-dir", "learn"],
            "tasks verify": ["tasks", "verify", "--task", "4", "--learn-dir", "learn"],
            "rl train": ["rl", "train", "--task", "4", "--steps", "64", "--learn-dir", "learn", "--out", "run"],
            "shaping diagnose": ["shaping", "diagnose", "--task", "4", "--reward", "random", "--learn-dir", "learn"],
            "experiments run": ["experiments", "run", "s.toml", "--out", "g"]}[command]
    Path("s.toml").write_text('tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\nlearn_dir = "learn"\n')
    refused(capsys, argv, "learn", names=f"{bombed_learn}: its header declares 100,000,000,000 bytes of data")
    assert not any(Path(p).exists() for p in ("t.png", "run", "g"))  # the grid's check: before its folder


@pytest.mark.unit
@pytest.mark.parametrize("case, names", [
    ("claims more", "its header declares 100,000,000,000 bytes of data, the file holds 1,037"),
    ("cut short", "its header declares 1,037 bytes of data, the file holds 500"),
    ("object array", "an object array"),
    ("another dtype", "expected a 1-d uint8 array, found float64"),
    ("another shape", "expected a 1-d uint8 array, found uint8 of shape (2, 3)"),
    ("not npy", "not a readable .npy array (a serialized emulator state: format version 32.98"),
    ("fifo", "not a regular file"),
    ("too big", "at most 1,048,576 expected"),
])
def test_npy_headers_are_checked_before_any_allocation(tmp_path, case, names):
    """One reader for every .npy file (start states, data sets, feature caches): its header
    against what the file must hold, before a byte is allocated or mapped."""
    from extlearn.game.state import load_state_file

    f, data = tmp_path / "ckpt.npy", bytes(1037)  # as long as LEARN's states
    if case == "claims more":
        _claims(f, (10**11,), data=data)
    elif case == "cut short":
        _claims(f, (len(data),), data=data[:500])
    elif case == "object array":
        np.save(f, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    elif case == "another dtype":
        np.save(f, np.zeros(8))
    elif case == "another shape":
        np.save(f, np.zeros((2, 3), dtype=np.uint8))
    elif case == "not npy":
        f.write_bytes(b"\x93NUMPY but not a header")
    elif case == "fifo":
        os.mkfifo(f)  # would block np.load for ever
    else:
        with open(f, "wb") as w:
            w.truncate(2**21)  # sparse: nothing written
    with pytest.raises(ExtlearnError, match=names.replace("(", r"\(").replace(")", r"\)")) as e:
        load_state_file(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_a_grid_of_too_many_runs_is_refused_at_once(here, capsys):
    """15 tasks x 4 kinds x 10^5 seeds validated for minutes, then wrote its grid and started."""
    seeds = ", ".join(map(str, range(50_001)))
    Path("s.toml").write_text(f'tasks = [4, 5]\nrewards = ["none"]\nseeds = [{seeds}]\nsteps = 64\n'
                              'learn_dir = "nowhere"\n')
    t0 = time.monotonic()
    refused(capsys, ["experiments", "run", "s.toml", "--out", "g"], here,
            names="s.toml: 100,002 runs; a grid holds at most 100,000")
    assert time.monotonic() - t0 < 10 and not Path("g").exists()


@pytest.mark.unit
def test_a_grid_spec_size_is_checked_in_well_under_a_second():
    from extlearn.experiments.spec import MAX_RUNS, GridSpec

    spec = GridSpec(tasks=list(range(1, 16)), rewards=["none", "random", "oracle-progress", "oracle-milestones"],
                    seeds=list(range(10**5)), steps=64)
    t0 = time.monotonic()
    with pytest.raises(ExtlearnError, match="6,000,000 runs; a grid holds at most 100,000"):
        spec.validate()
    assert time.monotonic() - t0 < 1.0
    assert MAX_RUNS == 100_000
    ok = GridSpec(tasks=[4, 5], rewards=["none", "ext-learn"], seeds=[0, 1], instructions=[1, 2, 3], steps=64)
    assert ok.size() == len(ok.runs()) == 16


@pytest.mark.parametrize("argv, names", [
    (["align", "calibrate", "run", "--pairs", str(10**12)], "--pairs 1000000000000: expected 100..1,000,000"),
    (["align", "features", "--data", "ds", "--workers", str(10**6)], "--workers 1000000: expected 1..256"),
    (["experiments", "run", "s.toml", "--out", "g", "--workers", str(10**6)], "--workers 1000000: expected 1..256"),
])
def test_counts_on_the_command_line_have_an_upper_bound(tiny_runs, here, capsys, argv, names):
    shutil.copytree(tiny_runs["learn"], "run")
    Path("run/state.json").write_text(json.dumps({"done": True}))  # finished: the fit would be next
    refused(capsys, argv, here, names=names)
    assert not Path("g").exists()


# -- options given twice ------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, names", [
    (["rl", "train", "--task", "4", "--task", "6", "--out", "run"], "--task given twice (4, then 6)"),
    (["rl", "train", "--task", "4", "--instruction-task", "6", "--instruction-task", "7", "--reward", "ext-learn",
      "--out", "run"], "--instruction-task given twice (6, then 7)"),
    (["rl", "train", "--task", "4", "--out", "a", "--out", "b"], "--out given twice (a, then b)"),
    (["tasks", "verify", "--task", "4", "--task", "6"], "--task given twice (4, then 6)"),
    (["tasks", "verify", "--task", "4", "4", "--task", "5"], "--task given twice (4 4, then 5)"),
    (["shaping", "diagnose", "--task", "4", "--reward", "random", "--epsilon", "0", "--epsilon", "0.5"],
     "--epsilon given twice (0.0, then 0.5)"),
    (["experiments", "run", "s.toml", "--out", "a", "--out", "b"], "--out given twice (a, then b)"),
])
def test_an_option_given_twice_with_different_values_is_refused(here, capsys, argv, names):
    usage_refused(capsys, argv, names)
    assert not any(Path(p).exists() for p in ("run", "a", "b"))


@pytest.mark.unit
def test_an_option_given_twice_is_taken_only_with_the_same_value(capsys):
    from extlearn.cli import build_parser

    args = build_parser().parse_args(["rl", "train", "--task", "4", "--task", "4", "--out", "run"])
    assert args.task == 4 and args.out == "run"
    args = build_parser().parse_args(["experiments", "run", "s.toml", "--out", "g", "--reuse", "a", "--reuse", "b"])
    assert args.reuse == ["a", "b"]  # an option meant to repeat still appends
    with pytest.raises(SystemExit):
        build_parser().parse_args(["rl", "train", "--task", "4", "--out", "run", "--task", "5"])


# -- tasks show draws its goal frame, or says why not ------------------------------------------------

@pytest.mark.parametrize("what", ["empty folder", "no goal"])
def test_show_without_a_solution_that_reaches_the_goal_is_one_line(here, learn_dir, capsys, what):
    from extlearn.game.solutions import SOLUTIONS_DIR

    Path("sols").mkdir()
    if what == "no goal":
        rec = json.loads((SOLUTIONS_DIR / "task_04.json").read_text())
        Path("sols/task_04.json").write_text(json.dumps({**rec, "actions": rec["actions"][:5]}))
    names = "no stored solution for task 4" if what == "empty folder" else "does not reach task 4's goal"
    refused(capsys, ["tasks", "show", "4", "--solutions", "sols", "--out", "t.png", "--learn-dir", str(learn_dir)],
            "sols", names=f"sols/task_04.json: {names}")
    assert not Path("t.png").exists()
