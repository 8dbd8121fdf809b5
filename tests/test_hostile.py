"""Hostile input, round two (issue 26): each case is one line naming the file or flag, exit 2,
nothing of the input changed, and nothing reaches main()'s last-resort net ("unexpected")."""

import gzip
import json
import os
import shutil
import zlib
from pathlib import Path

import pytest
from conftest import SHARED
from packs import members, rewrite_packed, run_ids

from extlearn.cli import main
from extlearn.common.archive import write_archive

ROOT = Path(__file__).resolve().parents[1]
PACK = ROOT / "results" / "tune-50k" / "base"
RUNS = ("t04-none-s0-e8a302552a", "t04-none-s1-23f8484744")


def snapshot(*folders) -> dict:
    out = {}
    for folder in folders:
        for p in sorted(Path(folder).rglob("*")):
            if p.is_symlink():
                out[str(p)] = ("link", os.readlink(p))
            elif p.is_file():
                out[str(p)] = p.read_bytes()
            else:
                out[str(p)] = "dir"
    return out


def refused(capsys, argv, *inputs, names: str) -> str:
    """Runs the command: exit 2, one stderr line naming ``names``, the inputs unchanged."""
    before = snapshot(*inputs)
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert names in err[0] and "unexpected" not in err[0], err[0]
    assert snapshot(*inputs) == before
    return err[0]


@pytest.fixture
def grid(tmp_path):
    """Two finished ExtOnly runs of the committed tuning pack, as a grid folder of run folders
    (``result.json`` with the arguments, ``episodes.jsonl.gz``: how packs kept runs until
    2026-12-17, and still read)."""
    from extlearn.rl.records import read_config, read_episodes, read_result

    g = tmp_path / "grid"
    (g / "runs").mkdir(parents=True)
    shutil.copyfile(PACK / "grid.json", g / "grid.json")
    for r in RUNS:
        src, dest = PACK / "runs" / r, g / "runs" / r
        dest.mkdir()
        (dest / "result.json").write_text(json.dumps({**read_result(src / "result.json"),
                                                      "args": read_config(src)["args"]}))
        lines = "".join(json.dumps(e) + "\n" for e in read_episodes(src / "episodes.jsonl"))
        (dest / "episodes.jsonl.gz").write_bytes(gzip.compress(lines.encode(), mtime=0))
    return g


@pytest.fixture
def packed(tmp_path):
    """The same two runs as the pack keeps them: members of one archive, ``runs.zip``."""
    g = tmp_path / "packed"
    g.mkdir()
    shutil.copyfile(PACK / "grid.json", g / "grid.json")
    held = members(PACK / "runs.zip")
    write_archive(g / "runs.zip", {f"{r}.json": held[f"{r}.json"] for r in RUNS})
    return g


def _write_zip_bomb(f):
    """A member of 257 MB of spaces, 211 bytes on disk (a bzip2 stream, as the archive keeps them)."""
    import bz2
    import zipfile

    c = bz2.BZ2Compressor(9)
    stream = b"".join(c.compress(b" " * 2**20) for _ in range(257)) + c.flush()
    with zipfile.ZipFile(f, "w") as z:
        z.writestr(f"{RUNS[0]}.json.bz2", stream)


def _write_foreign_zip(f, name, compress_type):
    import zipfile

    with zipfile.ZipFile(f, "w") as z:
        z.writestr(name, b"{}", compress_type=compress_type)


def _write_gzip_bomb(f):
    """257 MB of spaces, 250 kB on disk."""
    c = zlib.compressobj(9, zlib.DEFLATED, 31)
    with open(f, "wb") as w:
        for _ in range(257):
            w.write(c.compress(b" " * 2**20))
        w.write(c.flush())


@pytest.mark.parametrize("damage, names", [
    ("link", "not a regular file"),
    ("not zip", "not a zip archive"),
    ("bomb", "decompresses to more than 268,435,456 bytes"),
    ("bad member", "unreadable, a damaged archive"),
    ("path member", "member '../../evil.json': expected a run id"),
    ("deflated member", "expected a stored bzip2 stream"),
    ("no records", "no 'records'"),
    ("ragged", "records: expected one list per field, all of one length"),
    ("fewer", "episode records, but result.json counts"),
    ("bad step", "episode 1: step"),
    ("bad deltas", "deltas: expected a list of fields"),
    ("version", "version 99"),
])
def test_a_damaged_packed_run_is_one_line(packed, capsys, damage, names):
    f, run = packed / "runs.zip", packed / "runs" / RUNS[0]
    if damage == "link":
        f.unlink()
        f.symlink_to("/dev/zero")
    elif damage == "not zip":
        f.write_bytes(b"\xff\xfe not a zip")
    elif damage == "bomb":
        _write_zip_bomb(f)
    elif damage == "path member":  # a name is looked up, never followed
        write_archive(f, {"../../evil.json": b"{}"})
    elif damage == "deflated member":  # another tool's zip
        import zipfile

        _write_foreign_zip(f, f"{RUNS[0]}.json.bz2", zipfile.ZIP_DEFLATED)
    elif damage == "bad member":  # the bzip2 stream of the first member's data, one byte changed
        data = bytearray(f.read_bytes())
        at = data.index(b"BZh9") + 40
        data[at] ^= 0xFF
        f.write_bytes(bytes(data))
    elif damage == "no records":
        rewrite_packed(run, lambda o: {k: v for k, v in o.items() if k != "records"})
    elif damage == "ragged":
        rewrite_packed(run, lambda o: {**o, "records": {**o["records"], "step": o["records"]["step"][:-1]}})
    elif damage == "fewer":
        rewrite_packed(run, lambda o: {**o, "records": {k: v[:-1] for k, v in o["records"].items()}})
    elif damage == "bad step":
        rewrite_packed(run, lambda o: {**o, "records": {**o["records"], "step": ["x"] + o["records"]["step"][1:]}})
    elif damage == "bad deltas":
        rewrite_packed(run, lambda o: {**o, "deltas": ["no such field"]})
    else:
        rewrite_packed(run, lambda o: {**o, "version": 99})
    err = refused(capsys, ["experiments", "report", str(packed)], packed, names=names)
    assert str(f) in err


def test_a_damaged_packed_run_of_the_older_layout_is_one_line(packed, capsys):
    """A pack of 2026-12-17 to 2026-12-21: one gzip file per run, ``runs/<id>.json.gz``."""
    (packed / "runs").mkdir()
    for r in RUNS:
        (packed / "runs" / f"{r}.json.gz").write_bytes(gzip.compress(members(packed / "runs.zip")[f"{r}.json"]))
    (packed / "runs.zip").unlink()
    f = packed / "runs" / f"{RUNS[0]}.json.gz"
    _write_gzip_bomb(f)
    err = refused(capsys, ["experiments", "report", str(packed)], packed, names="decompresses to more than")
    assert str(f) in err


# -- text is text -------------------------------------------------------------------------------

BAD_TEXTS = {"NUL": "go\x00left", "newline": "go left\nthen right", "ANSI escape": "\x1b[31mred\x1b[0m",
             "BEL": "ding\x07", "tab": "go\tleft", "lone surrogate": "go \udc80left", "line separator": "go\u2028left"}


@pytest.mark.parametrize("what", BAD_TEXTS)
def test_text_that_is_not_one_line_of_words_is_refused(what, tiny_runs, learn_dir, tmp_path, capsys):
    out = tmp_path / "run"
    refused(capsys, ["rl", "train", "--task", "4", "--reward", "learn", "--align-model", str(tiny_runs["learn"]),
                     "--text", BAD_TEXTS[what], "--steps", "64", "--learn-dir", str(learn_dir), "--out", str(out)],
            tiny_runs["learn"], names="text")
    assert not out.exists()


@pytest.mark.unit
@pytest.mark.parametrize("line, names", [('{"start_frame": 0, "text": "jump\\u0007"}', ":1: text"),
                                         ('{"start_frame": 0, "text": "a\\nb"}', ":1: text"),
                                         ("[" * 100_000, ":1: expected")])
def test_pairs_texts_are_checked(tmp_path, line, names):
    from extlearn.align.score import read_pairs
    from extlearn.common.errors import ExtlearnError

    f = tmp_path / "pairs.jsonl"
    f.write_text(line + "\n")
    with pytest.raises(ExtlearnError, match=names):
        read_pairs(f, 1000)


def test_a_spec_text_with_a_control_character_is_refused(tmp_path, learn_dir, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(f'tasks = [4]\nrewards = ["random"]\nseeds = [0]\nsteps = 64\nlearn_dir = "{learn_dir}"\n'
                    'text = "go\\u001bleft"\n')
    refused(capsys, ["experiments", "run", str(spec), "--out", str(tmp_path / "g")], tmp_path, names=str(spec))
    assert not (tmp_path / "g").exists()


# -- bounded, typed reads -----------------------------------------------------------------------

def test_a_result_that_links_to_dev_zero_is_refused(grid, capsys):
    res = grid / "runs" / RUNS[0] / "result.json"
    res.unlink()
    res.symlink_to("/dev/zero")
    refused(capsys, ["experiments", "report", str(grid)], grid, names=f"{res}: not a regular file")
    refused(capsys, ["experiments", "pack", str(grid), "--out", str(grid.parent / "p")], grid, names=str(res))
    assert not (grid.parent / "p").exists()


def test_a_result_of_another_version_is_refused(grid, capsys):
    res = grid / "runs" / RUNS[0] / "result.json"
    res.write_text(json.dumps({**json.loads(res.read_text()), "version": 99}))
    refused(capsys, ["experiments", "report", str(grid)], grid, names=f"{res}: version 99")


@pytest.mark.parametrize("damage, names", [
    ("empty", "0 episode records, but result.json counts"),
    ("blanks", "decompresses to more than"),
    ("cut", "a gzip stream cut short"),
])
def test_episode_records_are_checked_against_the_result(grid, capsys, damage, names):
    f = grid / "runs" / RUNS[1] / "episodes.jsonl.gz"
    if damage == "empty":
        f.write_bytes(gzip.compress(b"", mtime=0))
    elif damage == "blanks":
        _write_gzip_bomb(f)
    else:
        f.write_bytes(f.read_bytes()[:200])
    refused(capsys, ["experiments", "report", str(grid)], grid, names=names)


@pytest.mark.parametrize("name", ["grid.json", f"runs/{RUNS[0]}/result.json"])
def test_json_nested_too_deep_is_one_line(grid, capsys, name):
    f = grid / name
    f.write_text('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
    refused(capsys, ["experiments", "report", str(grid)], grid, names=f"{f}: JSON nested too deep")


def test_a_solution_nested_too_deep_is_one_line(tmp_path, learn_dir, capsys):
    sols = tmp_path / "sols"
    sols.mkdir()
    (sols / "task_04.json").write_text("[" * 100_000)
    refused(capsys, ["tasks", "verify", "--task", "4", "--solutions", str(sols), "--learn-dir", str(learn_dir)], sols,
            names="task_04.json")


@pytest.mark.unit
def test_a_deep_toml_spec_is_one_line(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text("tasks = " + "[" * 100_000 + "]" * 100_000 + "\n")
    refused(capsys, ["experiments", "run", str(spec), "--out", str(tmp_path / "g")], tmp_path, names="nested too deep")


@pytest.mark.unit
def test_a_huge_json_is_refused_before_it_is_read(tmp_path):
    from extlearn.common.errors import ExtlearnError
    from extlearn.common.fileio import read_json

    f = tmp_path / "big.json"
    with open(f, "wb") as w:
        w.truncate(65 * 2**20)  # sparse: nothing is written
    with pytest.raises(ExtlearnError, match="at most"):
        read_json(f)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(ExtlearnError, match="not a regular file"):
        read_json(fifo)  # would block forever if opened


# -- records believed without a look ------------------------------------------------------------

def test_a_pack_inside_its_own_grid_is_refused(grid, capsys):
    refused(capsys, ["experiments", "pack", str(grid), "--out", str(grid / "runs" / "packed")], grid,
            names="inside the grid it packs")
    assert not (grid / "runs" / "packed").exists()


def test_a_pack_of_another_grid_is_refused_and_of_the_same_grid_taken(grid, packed, tmp_path, capsys):
    """The pack's folder must hold this grid's pack: the same hash (not the same bytes: a later
    version's grid.json names settings added since, at their defaults)."""
    record = json.loads((grid / "grid.json").read_text())
    other = json.loads(json.dumps(record))
    other["digest"], other["spec"]["name"] = "0123456789abcdef", "another"
    (packed / "grid.json").write_text(json.dumps(other))
    refused(capsys, ["experiments", "pack", str(grid), "--out", str(packed)], grid, packed,
            names="holds another grid's pack ('another', hash 0123456789abcdef")
    (packed / "grid.json").write_text(json.dumps(record, indent=2))  # as written before shaping_obs existed
    (grid / "grid.json").write_text(json.dumps({**record, "spec": {**record["spec"], "shaping_obs": False}}))
    assert main(["experiments", "pack", str(grid), "--out", str(packed)]) == 0
    assert (packed / "grid.json").read_bytes() == (grid / "grid.json").read_bytes()
    assert run_ids(packed) == sorted(RUNS)


@pytest.mark.parametrize("run", ["../../x", "..", "a/b"])
def test_rerun_takes_run_ids_only(grid, tmp_path, capsys, run):
    refused(capsys, ["experiments", "rerun", str(grid), run, "--out", str(tmp_path / "again")], grid, names="run id")
    assert not (tmp_path / "again").exists()


def test_a_task_given_twice_is_refused(learn_dir, capsys):
    refused(capsys, ["tasks", "verify", "--task", "4", "4", "--learn-dir", str(learn_dir)], names="task 4 given twice")


# -- checkpoints that never vanish silently -----------------------------------------------------

@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory, learn_dir):
    """A PPO run stopped after its checkpoint (its result.json taken away: as if killed at the end)."""
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.train import train

    out = tmp_path_factory.mktemp("ckpt") / "run"
    train(TrainArgs(task=4, out=str(out), steps=1024, eval_steps=0, preset="fast", learn_dir=str(learn_dir)),
          progress=False)
    (out / "result.json").unlink()
    return out


@pytest.mark.parametrize("damage, names", [
    ("missing", "state.json: missing"),
    ("dev-zero", "not a regular file"),
    ("beyond budget", "1,000,000,000 steps, beyond this run's budget"),
    ("more episodes", "episode records, but the checkpoint counts"),
])
def test_a_checkpoint_whose_state_is_gone_or_wrong_is_refused(checkpointed, tmp_path, learn_dir, capsys, damage, names):
    run = tmp_path / "run"
    shutil.copytree(checkpointed, run)
    state = run / "checkpoint" / "state.json"
    good = json.loads(state.read_text())
    if damage == "missing":
        state.unlink()
    elif damage == "dev-zero":
        state.unlink()
        state.symlink_to("/dev/zero")
    elif damage == "beyond budget":
        state.write_text(json.dumps({**good, "steps": 10**9}))
    else:
        state.write_text(json.dumps({**good, "episodes": good["episodes"] + 1000}))
    err = refused(capsys, ["rl", "train", "--task", "4", "--steps", "1024", "--eval-steps", "0", "--preset", "fast",
                           "--learn-dir", str(learn_dir), "--out", str(run)], run, names=names)
    assert "train this run again from step 0" in err


# -- output paths checked before the work -------------------------------------------------------

@pytest.mark.parametrize("where", ["read-only", "under a file", "dangling link"])
def test_outputs_are_checked_before_the_work(where, tmp_path, learn_dir, capsys):
    if where == "read-only":
        if os.geteuid() == 0:
            pytest.skip("root writes anywhere: os.access says yes")
        base = tmp_path / "ro"
        base.mkdir()
        base.chmod(0o555)
        target = base / "x"
    elif where == "under a file":
        (tmp_path / "file").write_text("mine")
        target = tmp_path / "file" / "x"
    else:
        target = tmp_path / "link"
        target.symlink_to(tmp_path / "nowhere")
    demo = SHARED / "atari-demo" / "MontezumaRevenge.demo"
    for argv, flag in (
        (["tasks", "solve", "--task", "4", "--force", "--seconds", "300", "--solutions", str(target),
          "--learn-dir", str(learn_dir)], "solutions"),
        (["shaping", "trace", "--align-model", str(tmp_path), "--task", "4", "--out", str(target) + ".png",
          "--learn-dir", str(learn_dir)], "out"),
        (["data", "build", "--demo", str(demo), "--out", str(target)], "out"),
    ):
        if where == "dangling link" and argv[1] == "trace":
            (tmp_path / "link.png").symlink_to(tmp_path / "nowhere.png")
        refused(capsys, argv, tmp_path, names=flag)


def test_data_build_force_never_follows_a_link(tmp_path, capsys):
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("mine")
    link = tmp_path / "ds"
    link.symlink_to(real)
    demo = SHARED / "atari-demo" / "MontezumaRevenge.demo"
    refused(capsys, ["data", "build", "--demo", str(demo), "--out", str(link), "--force"], tmp_path,
            names="a symbolic link")


@pytest.mark.unit
@pytest.mark.parametrize("value", [-1, 1.5, True])
def test_dropout_is_named_as_a_probability(value):
    from extlearn.align.checkpoint import build_model
    from extlearn.common.errors import ExtlearnError

    with pytest.raises(ExtlearnError, match=r"dropout = .*: expected a probability in \[0, 1\)"):
        build_model({"model": "learn", "model_config": {"dropout": value}})


# -- no leftovers; an --out that is a file or a loop --------------------------------------------

@pytest.mark.unit
def test_a_failed_command_leaves_no_lock_or_folder_of_its_own(tmp_path):
    from extlearn.common.fileio import exclusive

    with pytest.raises(RuntimeError), exclusive(tmp_path / "new" / "run" / ".lock", "run"):
        raise RuntimeError("failed before its first write")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()
    with pytest.raises(RuntimeError), exclusive(tmp_path / "kept" / ".lock", "run"):
        (tmp_path / "kept" / "work.txt").write_text("half done")
        raise RuntimeError("failed after writing")
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["work.txt"]  # the work stays, the lock goes


@pytest.mark.parametrize("what", ["file", "loop"])
def test_an_out_that_is_a_file_or_a_link_loop_is_named(what, tmp_path, learn_dir, capsys):
    out = tmp_path / "out"
    if what == "file":
        out.write_text("mine")
    else:
        out.symlink_to(tmp_path / "out2")
        (tmp_path / "out2").symlink_to(out)
    spec = tmp_path / "s.toml"
    spec.write_text(f'tasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\nlearn_dir = "{learn_dir}"\n')
    for argv in (["rl", "train", "--task", "4", "--steps", "64", "--learn-dir", str(learn_dir), "--out", str(out)],
                 ["experiments", "run", str(spec), "--out", str(out)]):
        err = refused(capsys, argv, tmp_path, names=str(out))
        assert ("a file, not a folder" if what == "file" else "leads nowhere") in err


def test_show_refuses_a_solutions_folder_that_is_not_there(tmp_path, learn_dir, capsys):
    refused(capsys, ["tasks", "show", "4", "--solutions", str(tmp_path / "nowhere"), "--out", str(tmp_path / "t.png"),
                     "--learn-dir", str(learn_dir)], tmp_path, names="no such folder of solutions")
    assert not (tmp_path / "t.png").exists()


def test_pickles_that_link_to_dev_zero_are_refused(tmp_path, learn_dir, capsys):
    demo = tmp_path / "MontezumaRevenge.demo"
    demo.symlink_to("/dev/zero")
    refused(capsys, ["data", "build", "--demo", str(demo), "--out", str(tmp_path / "ds")], tmp_path, names="--demo")
    assert not (tmp_path / "ds").exists()
    learn = tmp_path / "learn"
    learn.mkdir()
    (learn / "game_state_ckpts").symlink_to(learn_dir / "game_state_ckpts")
    (learn / "test_lang_data.pkl").symlink_to("/dev/zero")
    refused(capsys, ["tasks", "list", "--learn-dir", str(learn)], tmp_path, names="test_lang_data.pkl")
    from extlearn.common.errors import ExtlearnError
    from extlearn.common.safe_pickle import load_pickle

    with pytest.raises(ExtlearnError, match="not a regular file"):  # the reader itself, whoever calls it
        load_pickle(demo)
