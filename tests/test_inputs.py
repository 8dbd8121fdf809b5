"""Damaged or hand-edited input files and out-of-range arguments: each is one ExtlearnError
naming the file (or argument) and what was expected, found before any work or any write."""

import json
import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import SHARED

from extlearn.common.errors import ExtlearnError

ROOT = Path(__file__).resolve().parents[1]
DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def tiny_ds(tmp_path_factory) -> Path:
    """Six human clips of room 1, no exploration clips."""
    from extlearn.data.build import BuildConfig, build

    path = tmp_path_factory.mktemp("inputs") / "ds"
    build(DEMO, path, BuildConfig(explore=0, explore_train=0, demo_frames=400), log=lambda m: None)
    return path


def _card(**changes):
    def edit(d: Path):
        card = json.loads((d / "dataset.json").read_text())
        for key, value in changes.items():
            *parents, last = key.split("__")
            obj = card
            for k in parents:
                obj = obj[k]
            if value is KeyError:
                del obj[last]
            else:
                obj[last] = value
        (d / "dataset.json").write_text(json.dumps(card))
    return edit


def _table(name: str, **columns):
    """Replace (a function of the old column, or None to drop) columns of a table."""
    def edit(d: Path):
        t = pq.read_table(d / name).to_pydict()
        for col, fn in columns.items():
            if fn is None:
                del t[col]
            else:
                t[col] = fn(t[col])
        pq.write_table(pa.table(t), d / name)
    return edit


def _actions(d: Path):
    a = np.load(d / "actions.npy")
    a[3, 7] = 200  # ALE aborts the process on it
    np.save(d / "actions.npy", a)


def _fifo(d: Path):
    (d / "ram_trace.npy").unlink()
    os.mkfifo(d / "ram_trace.npy")


DAMAGED = [
    ("no_counts", _card(counts=KeyError), r"dataset.json: counts: missing \(expected an object\)"),
    ("counts_str", _card(counts="many"), "dataset.json: counts: expected an object, found str"),
    ("clips_float", _card(counts__clips=6.0),
     "dataset.json: counts.clips: expected a non-negative integer, found float"),
    ("clips_str", _card(counts__clips="6"), "counts.clips: expected a non-negative integer, found str"),
    ("no_desc_count", _card(counts__descriptions=KeyError), "counts.descriptions: missing"),
    ("no_split", _card(split=KeyError), "dataset.json: split: missing"),
    ("no_val_rooms", _card(split__val_rooms=KeyError), "split.val_rooms: missing"),
    ("no_narrator", _card(narrator_version=KeyError), "narrator_version: missing"),
    ("no_demo_check", _card(demo_check=KeyError), "demo_check: missing"),
    ("exact_str", _card(demo_check__exact="2"), "demo_check.exact: expected a non-negative integer"),
    ("no_created", _card(created=KeyError), "created: missing"),
    ("version_float", _card(version=2.0), "data-set version 2.0 is not supported"),
    ("no_split_column", _table("clips.parquet", split=None), "clips.parquet: missing column 'split'"),
    ("no_room_column", _table("clips.parquet", room=None), "clips.parquet: missing column 'room'"),
    ("room_str", _table("clips.parquet", room=lambda c: [str(x) for x in c]),
     "column 'room' holds string, expected integers"),
    ("split_bogus", _table("clips.parquet", split=lambda c: c[:2] + ["bogus"] + c[3:]),
     "clips.parquet: row 2: split 'bogus', expected one of train, select, test"),
    ("desc_oob", _table("descriptions.parquet", clip=lambda c: c[:5] + [1000] + c[6:]),
     r"descriptions.parquet: row 5: clip 1000, expected a clip index in 0..5"),
    ("desc_neg", _table("descriptions.parquet", clip=lambda c: [-1] * len(c)), "row 0: clip -1, expected a clip index"),
    ("desc_null", _table("descriptions.parquet", text=lambda c: pa.array([None] * len(c), pa.string())),
     "descriptions.parquet: row 0: text is null"),
    ("desc_empty", _table("descriptions.parquet", text=lambda c: c[:9] + ["  "] + c[10:]),
     "descriptions.parquet: row 9: text is empty"),
    ("desc_number", _table("descriptions.parquet", text=lambda c: list(range(len(c)))),
     "column 'text' holds int64, expected strings"),
    ("actions_200", _actions, r"actions.npy: clip 3: action 200, expected ALE actions 0..17"),
    ("ram_fifo", _fifo, "ram_trace.npy: not a regular file"),
]


@pytest.mark.parametrize("name,damage,match", DAMAGED, ids=[c[0] for c in DAMAGED])
def test_a_damaged_data_set_is_refused_at_load(tiny_ds, tmp_path, name, damage, match):
    from extlearn.data.store import load_dataset

    d = tmp_path / name
    shutil.copytree(tiny_ds, d)
    damage(d)
    with pytest.raises(ExtlearnError, match=match) as e:
        load_dataset(d)
    assert "\n" not in str(e.value) and str(d) in str(e.value)


def test_a_good_data_set_loads_as_before(tiny_ds):
    from extlearn.data.store import load_dataset

    ds = load_dataset(tiny_ds)
    assert len(ds) == 6 and ds.desc_clip.dtype == np.int64 and len(ds.desc_text) == ds.card["counts"]["descriptions"]
    assert all(isinstance(t, str) and t for t in ds.desc_text) and set(ds.split) == {"train"}


SHEET = ["data", "sheet", "{ds}", "--out", "{out}/s.png", "-n", "2"]
FEATURES = ["align", "features", "--data", "{ds}", "--image-encoder", "agent-track", "--workers", "1"]


@pytest.mark.parametrize("command", [SHEET, FEATURES], ids=["data-sheet", "align-features"])
def test_an_out_of_range_action_is_one_line_and_nothing_is_written(tiny_ds, tmp_path, command):
    """ALE aborts natively on action 200 (exit 255, or a pool worker gone and the pool hung):
    the set is refused at load, before a sheet or a features/ cache is started."""
    d = tmp_path / "ds"
    shutil.copytree(tiny_ds, d)
    _actions(d)
    before = sorted(p.name for p in d.iterdir())
    args = [a.format(ds=d, out=tmp_path) for a in command]
    p = subprocess.run([sys.executable, "-m", "extlearn", *args], cwd=ROOT, env=ENV, capture_output=True, text=True,
                       check=False, timeout=120)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr[-500:]
    assert lines[0] == f"error: {d / 'actions.npy'}: clip 3: action 200, expected ALE actions 0..17"
    assert sorted(p.name for p in d.iterdir()) == before and not (tmp_path / "s.png").exists()


def test_sheet_seed_and_source_are_checked(tiny_ds):
    from extlearn.data.sheet import pick_clips
    from extlearn.data.store import load_dataset

    ds = load_dataset(tiny_ds)
    with pytest.raises(ExtlearnError, match="^seed -1: expected a non-negative integer$"):
        pick_clips(ds, 2, -1)
    with pytest.raises(ExtlearnError, match="^source explore: no clip of .* comes from this source$") as e:
        pick_clips(ds, 2, 0, "explore")  # the tiny set has no exploration clips
    assert e.value.for_command_line().startswith("--source explore: ")
    assert pick_clips(ds, 2, 0, "human") == pick_clips(ds, 2, 0)


@pytest.mark.parametrize("out", ["", ".", "/", ".."])
def test_a_data_set_out_without_a_name_is_refused(out):
    from extlearn.data.build import BuildConfig, build

    with pytest.raises(ExtlearnError, match="^out .*: expected the path of a folder, ending in its name"):
        build(DEMO, out, BuildConfig(explore=0, explore_train=0, demo_frames=400), log=lambda m: None)


@pytest.fixture(scope="module")
def demo_head():
    from extlearn.common.safe_pickle import load_pickle

    d = load_pickle(DEMO)
    return {"actions": list(d["actions"][:300]), "checkpoints": d["checkpoints"][:2],
            "checkpoint_action_nr": [100, 200]}


BAD_DEMOS = [
    ("nr_scalar", {"checkpoint_action_nr": 100}, "checkpoint_action_nr: expected a list of non-negative integers"),
    ("nr_float", {"checkpoint_action_nr": [100.5, 200.5]},
     "checkpoint_action_nr: expected a list of non-negative integers"),
    ("ck_big", {"checkpoints": [[300] * 2000] * 2}, r"checkpoint 0: expected a list of integers in 0..255"),
    ("ck_neg", {"checkpoints": [[-1] * 2000] * 2}, r"checkpoint 0: expected a list of integers in 0..255"),
    ("act_huge", {"actions": [10**30] * 300}, r"actions: expected a list of integers in 0..17"),
    ("act_neg", {"actions": [-1] * 300}, r"actions: expected a list of integers in 0..17"),
    ("act_18", {"actions": [0] * 299 + [18]}, r"actions: expected a list of integers in 0..17"),
    ("act_float", {"actions": [1.5] * 300}, r"actions: expected a list of integers in 0..17"),
]


@pytest.mark.parametrize("name,change,match", BAD_DEMOS, ids=[c[0] for c in BAD_DEMOS])
def test_bad_demo_arrays_are_one_line_errors(demo_head, tmp_path, name, change, match):
    from extlearn.data.demo import load_demo

    path = tmp_path / f"{name}.demo"
    path.write_bytes(pickle.dumps({**demo_head, **change}, protocol=2))
    with pytest.raises(ExtlearnError, match=f"^{re.escape(str(path))}: {match}$"):
        load_demo(path)


def test_a_good_demo_head_still_loads(demo_head, tmp_path):
    from extlearn.data.demo import load_demo

    path = tmp_path / "short.demo"
    path.write_bytes(pickle.dumps(demo_head, protocol=2))
    demo = load_demo(path)
    assert demo.frames == 300 and demo.actions.dtype == np.uint8 and list(demo.checkpoint_frames) == [100, 200]


BAD_SOLUTIONS = [
    ("task_str", {"task": "four"}, "task: expected an integer, not 'four'"),
    ("task_null", {"task": None}, "task: expected an integer, not None"),
    ("fs0", {"frameskip": 0}, r"frameskip: expected an integer in 1..100, not 0"),
    ("fs_neg", {"frameskip": -3}, r"frameskip: expected an integer in 1..100, not -3"),
    ("fs_float", {"frameskip": 4.5}, r"frameskip: expected an integer in 1..100, not 4.5"),
    ("fs_huge", {"frameskip": 10**9}, r"frameskip: expected an integer in 1..100"),
    ("noops_neg", {"noops": -5}, r"noops: expected an integer in 0..999, not -5"),
    ("noops_huge", {"noops": 10**9}, r"noops: expected an integer in 0..999"),
    ("act_float", {"actions": [12.9, 3]}, "actions: expected a list of integers"),
    ("act_bool", {"actions": [True, False]}, "actions: expected a list of integers"),
    ("act_str", {"actions": "0123"}, "actions: expected a list of integers"),
    ("act_empty", {"actions": []}, r"actions: expected a list of integers \(at least one\)"),
    ("act_long", {"actions": [0] * 5000}, "actions: 5000, expected at most 991"),
]


@pytest.mark.parametrize("name,change,match", BAD_SOLUTIONS, ids=[c[0] for c in BAD_SOLUTIONS])
def test_bad_solution_files_are_refused_before_replay(tmp_path, name, change, match):
    from extlearn.game.solutions import load_solution, solution_path

    rec = json.loads(solution_path(4).read_text())
    (tmp_path / "task_04.json").write_text(json.dumps({**rec, **change}))
    path = re.escape(str(tmp_path / "task_04.json"))
    with pytest.raises(ExtlearnError, match=rf"^{path}: not a solution file \({match}"):
        load_solution(4, tmp_path)


def test_shipped_solutions_still_load():
    from extlearn.game.solutions import load_solution
    from extlearn.game.tasks import TASKS

    for t in TASKS:
        rec = load_solution(t)
        assert rec["task"] == t and rec["frameskip"] == 4 and all(type(a) is int for a in rec["actions"])


@pytest.mark.parametrize("seed", ["-1", str(2**31), str(2**70)])
def test_solve_seed_outside_ales_range_is_refused_up_front(tmp_path, capsys, seed):
    from extlearn.cli import main

    rc = main(["tasks", "solve", "--task", "4", "--seconds", "1", "--seed", seed, "--solutions", str(tmp_path / "s")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == [f"error: --seed {seed}: expected an integer in 0..2147483647"]
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("sentence,match", [("", "expected words, not ''"), ("   ", "expected words"),
                                            ("go " * 200, "600 characters; at most 500")])
def test_learn_instructions_must_be_words(tmp_path, sentence, match):
    from extlearn.game.tasks import load_instructions

    path = tmp_path / "test_lang_data.pkl"
    recs = [{"sentence": "go down the ladder"}] * 45
    recs[7] = {"sentence": sentence}
    path.write_bytes(pickle.dumps(recs, protocol=2))
    with pytest.raises(ExtlearnError, match=f"^{re.escape(str(path))}: record 7 sentence: {match}"):
        load_instructions(path)
    recs[7] = {"sentence": " climb "}
    path.write_bytes(pickle.dumps(recs, protocol=2))
    assert load_instructions(path)[3] == ["go down the ladder", "climb", "go down the ladder"]
