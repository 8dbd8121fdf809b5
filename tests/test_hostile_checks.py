"""Check, then write (issue 45, item 5): every option and input is checked before the first
output line, folder or minute of work."""

import shutil

import pytest
from conftest import SHARED
from packs import members, rewrite_packed
from test_hostile import PACK, RUNS, _write_zip_bomb, refused

from extlearn.common.archive import write_archive

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"


def test_demo_frames_beyond_the_demo_is_refused_before_the_first_stage(tmp_path, learn_dir, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = refused(capsys, ["demo", "--demo", str(DEMO), "--learn-dir", str(learn_dir), "--out", "d",
                           "--demo-frames", "1000000000000"], tmp_path, names="--demo-frames")
    assert "53061 frames" in err and not (tmp_path / "d").exists()
    assert "[demo" not in capsys.readouterr().out


def test_align_eval_checks_phi_on_play_options_before_the_evaluation(tiny_runs, learn_dir, tmp_path, capsys):
    """A bad --epsilon is named before the evaluation reads --data (which is not there)."""
    base = ["align", "eval", str(tiny_runs["ext-learn"]), "--phi-on-play", "--data", str(tmp_path / "nowhere")]
    refused(capsys, base + ["--learn-dir", str(learn_dir), "--epsilon", "2"], tiny_runs["ext-learn"], names="epsilon")
    refused(capsys, base + ["--learn-dir", str(tmp_path)], tiny_runs["ext-learn"], names=str(tmp_path))


@pytest.mark.parametrize("damage, names", [
    ("bomb", "decompresses to more than 268,435,456 bytes"),
    ("fewer records", "episode records, but result.json counts"),
])
def test_reuse_of_a_damaged_pack_is_refused_before_the_grid_folder_is_written(tmp_path, learn_dir, capsys, monkeypatch,
                                                                               damage, names):
    """``--reuse PACK`` reads and checks each run it would copy (result, config, episode records)
    before the new grid's folder is made: a bzip2 bomb or a damaged member leaves no folder."""
    monkeypatch.chdir(tmp_path)
    pack = tmp_path / "pack"
    pack.mkdir()
    shutil.copyfile(PACK / "grid.json", pack / "grid.json")
    if damage == "bomb":
        _write_zip_bomb(pack / "runs.zip")
    else:
        write_archive(pack / "runs.zip", {f"{RUNS[0]}.json": members(PACK / "runs.zip")[f"{RUNS[0]}.json"]})
        rewrite_packed(pack / "runs" / RUNS[0],
                       lambda o: {**o, "records": {k: v[:-1] for k, v in o["records"].items()}})
    # the pack's run t04-none-s0 (one seed: a run not found there would train 50,000 steps)
    (tmp_path / "s.toml").write_text(f'name = "reuse"\ntasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 50000\n'
                                     f'preset = "fast"\neval_steps = 10000\nlearn_dir = "{learn_dir}"\n')
    err = refused(capsys, ["experiments", "run", "s.toml", "--out", "g", "--workers", "1", "--reuse", "pack"],
                  pack, names=names)
    assert "runs.zip" in err and not (tmp_path / "g").exists()


@pytest.mark.parametrize("argv, names", [
    (["rl", "train", "--task", "4", "--out", "run\udcff"], "--out 'run\\udcff': not UTF-8 text"),
    (["experiments", "report", "\udcffgrid"], "OUT '\\udcffgrid': not UTF-8 text"),
    (["tasks", "verify", "--task", "4", "--solutions", "s\udcff"], "--solutions"),
])
def test_a_value_that_is_not_utf8_is_named_before_the_command_runs(tmp_path, monkeypatch, capsys, argv, names):
    """A byte such as 0xff from the shell (a lone surrogate to Python) is one line naming its option,
    quoted in ASCII, not a record that cannot be written (found by tests/test_flag_sweep.py)."""
    monkeypatch.chdir(tmp_path)
    refused(capsys, argv, tmp_path, names=names)
    assert list(tmp_path.iterdir()) == []


def test_rl_train_into_the_current_folder_resumes_without_reaching_the_net(tmp_path, learn_dir, monkeypatch, capsys):
    """``--out .`` (a path with no name): a run whose result and episode records are gone resumes from its
    checkpoint or says what to delete, in one line; the packed-run lookup once reached the net with
    "PosixPath('.') has an empty name" (found beside tests/test_flag_sweep.py)."""
    import json

    from extlearn.cli import main
    from extlearn.rl.records import archive_path, packed_path

    monkeypatch.chdir(tmp_path)
    argv = ["rl", "train", "--task", "4", "--steps", "64", "--eval-steps", "0", "--preset", "learn",
            "--learn-dir", str(learn_dir), "--out", ".", "--json"]
    assert main(argv) == 0
    (tmp_path / "result.json").unlink()
    (tmp_path / "episodes.jsonl").unlink()
    counted = json.loads((tmp_path / "checkpoint" / "state.json").read_text())["episodes"]
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert "unexpected" not in err and code == (0 if counted == 0 else 2), err
    assert packed_path(tmp_path / "runs" / "..") == tmp_path.with_name(tmp_path.name + ".json.gz")
    assert archive_path(tmp_path / "runs" / "t04" / "sub" / "..") == tmp_path / "runs.zip"
