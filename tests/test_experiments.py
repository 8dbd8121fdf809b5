"""Grids: spec checks, kill and resume (every run done exactly once), report from stored results."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from packs import members, rewrite_packed, run_ids

from extlearn.common.errors import ExtlearnError
from extlearn.experiments.runner import prepare_grid, run_grid
from extlearn.experiments.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]


def _spec(tmp_path, tiny_runs, learn_dir, **change) -> Path:
    body = {
        "name": '"tiny"', "tasks": "[4, 6]", "rewards": '["none", "learn"]', "seeds": "[0, 1]", "steps": "128",
        "preset": '"learn"', "eval_steps": "64", "learn_dir": f'"{learn_dir}"',
    }
    body.update({k: v for k, v in change.items()})
    text = "\n".join(f"{k} = {v}" for k, v in body.items())
    text += f'\n[align_models]\nlearn = "{tiny_runs["learn"]}"\n'
    path = tmp_path / "grid.toml"
    path.write_text(text)
    return path


def test_spec_errors(tmp_path, tiny_runs, learn_dir):
    with pytest.raises(ExtlearnError, match="unknown task 99"):
        load_spec(_spec(tmp_path, tiny_runs, learn_dir, tasks="[4, 99]"))
    with pytest.raises(ExtlearnError, match="unknown reward kind 'language'"):
        load_spec(_spec(tmp_path, tiny_runs, learn_dir, rewards='["none", "language"]'))
    # a kind whose model ships reads it where the spec names none, and the hash holds it as if named
    from extlearn.align.shipped import default_run

    shipped = load_spec(_spec(tmp_path, tiny_runs, learn_dir, rewards='["ext-learn"]'))
    assert shipped.align_models["ext-learn"] == default_run("ext-learn")
    named = _spec(tmp_path, tiny_runs, learn_dir, rewards='["ext-learn"]').read_text()
    (tmp_path / "named.toml").write_text(named + f'ext-learn = "{default_run("ext-learn")}"\n')
    assert load_spec(tmp_path / "named.toml").digest() == shipped.digest()
    with pytest.raises(ExtlearnError, match="unknown key"):
        load_spec(_spec(tmp_path, tiny_runs, learn_dir, budget="5"))
    with pytest.raises(ExtlearnError, match="no such grid spec"):
        load_spec(tmp_path / "nope.toml")


def test_grid_killed_and_resumed_runs_everything_once_and_reports(tmp_path, tiny_runs, learn_dir, monkeypatch,
                                                                   capsys):
    spec_path = _spec(tmp_path, tiny_runs, learn_dir)
    grid = tmp_path / "grid"
    proc = subprocess.Popen([sys.executable, "-m", "extlearn", "experiments", "run", str(spec_path), "--out", str(grid),
                             "--workers", "1", "--no-report"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "OMP_NUM_THREADS": "1"}, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not list(grid.glob("runs/*/result.json")):
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    os.killpg(proc.pid, signal.SIGKILL)  # the pool's worker too
    proc.wait()
    first = {p: p.stat().st_mtime_ns for p in grid.glob("runs/*/result.json")}
    assert 1 <= len(first) < 8
    spec = load_spec(spec_path)
    capsys.readouterr()
    counts = run_grid(spec, grid, workers=2)
    assert counts == {"total": 8, "done": 8, "failed": 0, "ran": 8 - len(first), "reused": 0}
    lines = capsys.readouterr().err.strip().splitlines()  # not a terminal: a line per run, for a log file
    assert [line.split(" runs ended")[0] for line in lines] == [f"grid: {n}/8" for n in range(len(first) + 1, 9)]
    ran = 8 - len(first)  # the time left once each of the two workers has ended a run
    assert [", about " in line for line in lines] == [n >= min(2, ran) for n in range(1, ran + 1)]
    assert all(" finished; 0 failed so far)" in line for line in lines) and lines[-1].endswith("about 0 s left")
    results = sorted(grid.glob("runs/*/result.json"))
    assert len(results) == 8
    assert all(p.stat().st_mtime_ns == t for p, t in first.items()), "finished runs are not run again"
    assert all(json.loads(p.read_text())["steps"] == 128 for p in results)
    assert prepare_grid(spec, grid) == []

    import extlearn.rl.train as train_module

    def no_training(*a, **k):
        raise AssertionError("the report must not train")

    monkeypatch.setattr(train_module, "train", no_training)
    from extlearn.experiments.report import write_report
    from extlearn.experiments.stats import summarize

    page = write_report(grid).read_text()
    assert "Ext+Lang (LEARN)" in page and "data:image/png;base64" in page
    s = summarize(grid)
    assert set(s["overall"]) == {"none", "learn"} and set(s["per_task"]) == {"4", "6"}
    for kind in ("none", "learn"):
        for metric in ("auc", "final_successes"):
            v = s["overall"][kind][metric]
            assert v["ci"][0] <= v["mean"] <= v["ci"][1]
    p = s["paired"]["learn_vs_none"]  # every learn run has its ExtOnly partner (same task, seed)
    assert p["pairs"] == s["runs"]["none"] and p["tasks"] == 2
    assert {"auc_ratio", "ci", "ci_unbounded", "auc_diff", "final_successes_ratio", "final_successes_ci",
            "final_successes_ci_unbounded"} <= set(p)
    assert "AUC / ExtOnly" in page
    n = p["auc_pairs_ahead"]
    assert n["ahead"] + n["level"] + n["behind"] == p["pairs"] and f"<td>{n['ahead']} / {n['level']} / " in page
    assert "phi along task 4's stored solution" in page and 'alt="fig_phi_traces.png"' in page
    assert "Not drawn" not in page

    from extlearn.experiments.pack import pack_grid

    packed = tmp_path / "packed"
    r = pack_grid(grid, packed)
    assert r["packed"] == 8 and r["unfinished"] == 0
    assert not list(packed.rglob("checkpoint")) and not list(packed.rglob("tb")) and not list(packed.rglob("*.jsonl"))
    assert sorted(p.name for p in packed.iterdir() if p.name in ("runs", "runs.zip")) == ["runs.zip"]
    assert run_ids(packed) == sorted(f.name for f in (grid / "runs").iterdir()), "one archive, a member per run"
    assert summarize(packed) == s, "the packed copy alone gives every figure"
    # one member per run: result, arguments and episode records, read through the run's folder path
    from extlearn.rl.records import read_config, read_episodes

    assert not list(packed.rglob("config.json"))
    for folder in (grid / "runs").iterdir():
        assert read_config(packed / "runs" / folder.name) == json.loads((folder / "config.json").read_text())
        assert read_episodes(packed / "runs" / folder.name / "episodes.jsonl") == read_episodes(
            folder / "episodes.jsonl")
    first_bytes = (packed / "runs.zip").read_bytes()
    pack_grid(grid, packed)
    assert (packed / "runs.zip").read_bytes() == first_bytes
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(ExtlearnError, match="not a packed grid"):
        pack_grid(grid, mine)
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    import shutil

    moved = tmp_path / "moved"  # a copy whose reward model is not here any more
    shutil.copytree(packed, moved)
    for run in run_ids(moved):  # a pack keeps the arguments with the result
        if run.startswith("t04-learn-"):
            rewrite_packed(moved / "runs" / run,
                           lambda o: {**o, "args": {**o["args"], "align_model": str(tmp_path / "gone")}})
    page = write_report(moved).read_text()
    assert "Not drawn" in page and f"{tmp_path / 'gone'}: not a run folder" in page
    assert 'alt="fig_phi_traces.png"' not in page

    other = load_spec(_spec(tmp_path, tiny_runs, learn_dir, seeds="[5]"))
    with pytest.raises(ExtlearnError, match="results of another grid"):
        run_grid(other, grid, progress=False)

    # A pack goes on in a later session: copied back as a grid folder, with the reward model
    # at another path, nothing is left to run; a model with other weights is another grid.
    import shutil

    from safetensors.torch import load_file, save_file

    restored, moved = tmp_path / "later" / "grid", tmp_path / "later" / "learn"
    shutil.copytree(packed, restored)
    shutil.copytree(tiny_runs["learn"], moved)
    later = load_spec(_spec(tmp_path, {"learn": moved}, learn_dir))
    assert later.digest() == spec.digest() and prepare_grid(later, restored) == []
    assert run_grid(later, restored, progress=False)["ran"] == 0
    assert pack_grid(restored, tmp_path / "repacked")["packed"] == 8
    assert summarize(tmp_path / "repacked") == s
    # Any one run re-trained from its packed record, with its reward model at another path,
    # gives the same result.json and episodes; a changed record is caught, another model refused.
    from extlearn.experiments.rerun import rerun

    monkeypatch.undo()  # this one trains
    lang_run = next(r for r in run_ids(packed) if "-learn-" in r)
    assert rerun(packed, lang_run, tmp_path / "rerun", align_model=str(moved), progress=False)["differences"] == []
    tampered = tmp_path / "tampered"
    shutil.copytree(packed, tampered)
    res = tampered / "runs" / lang_run
    rewrite_packed(res, lambda o: {**o, "episodes": int(f"1{o['episodes']}")})
    p = subprocess.run([sys.executable, "-m", "extlearn", "experiments", "rerun", str(tampered), lang_run, "--out",
                        str(tmp_path / "rerun2")], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert p.returncode == 1 and "NOT reproduced" in p.stdout and "episodes: 1" in p.stdout, p.stdout + p.stderr[-2000:]
    with pytest.raises(ExtlearnError, match="this would be another run .*give --align-model"):
        rerun(packed, lang_run, tmp_path / "rerun3", align_model=str(tiny_runs["ext-learn"]), progress=False)
    with pytest.raises(ExtlearnError, match="exists; a re-run goes into a new folder"):
        rerun(packed, lang_run, tmp_path / "rerun", progress=False)
    with pytest.raises(ExtlearnError, match="no finished run there"):
        rerun(packed, "t04-nope", tmp_path / "rerun4", progress=False)
    rewrite_packed(res, lambda o: {k: v for k, v in o.items() if k != "args"})
    with pytest.raises(ExtlearnError, match="runs.zip: .*json: no 'args'"):
        rerun(tampered, lang_run, tmp_path / "rerun5", progress=False)
    # Another grid sharing runs (here: ExtOnly's) copies them from a grid or a pack, trains nothing.
    shares = load_spec(_spec(tmp_path, tiny_runs, learn_dir, name='"tiny-none"', rewards='["none"]'))
    assert shares.digest() != spec.digest()
    counts = run_grid(shares, tmp_path / "shares", progress=False, reuse=(packed,))
    assert counts == {"total": 4, "done": 4, "failed": 0, "ran": 0, "reused": 4}
    assert not (tmp_path / "shares" / "runs").exists(), "packed runs are copied into the grid's archive"
    copied = members(tmp_path / "shares" / "runs.zip")
    assert len(copied) == 4 and all(data == members(packed / "runs.zip")[m] for m, data in copied.items())
    assert summarize(tmp_path / "shares")["overall"]["none"] == s["overall"]["none"]
    with pytest.raises(ExtlearnError, match="not a grid folder or pack"):
        run_grid(shares, tmp_path / "shares", progress=False, reuse=(tmp_path,))
    from extlearn.experiments.spec import run_id

    lang_ids = {run_id(r) for r in later.runs() if r.reward == "learn"}
    weights = load_file(str(moved / "best.safetensors"))
    save_file({k: v + 1 for k, v in weights.items()}, str(moved / "best.safetensors"))
    rebuilt = load_spec(_spec(tmp_path, {"learn": moved}, learn_dir))
    assert {r.align_model for r in rebuilt.runs()} == {r.align_model for r in later.runs()}  # same paths ...
    assert rebuilt.digest() != spec.digest()  # ... other weights
    assert {run_id(r) for r in rebuilt.runs() if r.reward == "learn"}.isdisjoint(lang_ids)
    with pytest.raises(ExtlearnError, match="results of another grid"):
        run_grid(rebuilt, restored, progress=False)
    with pytest.raises(ExtlearnError, match="expected one of local, ray"):
        run_grid(spec, grid, backend="slurm", progress=False)


# slow: a local Ray cluster on 2 cores took 976 s of a 73-min suite (measured beside a grid, 2026-12-16)
@pytest.mark.slow
def test_ray_backend_gives_the_local_results(tmp_path, tiny_runs, learn_dir):
    """The same grid on a local Ray instance: same runs, same step counts, same format."""
    pytest.importorskip("ray", reason="Ray is in the test extra: pip install -e '.[test]'")
    spec = load_spec(_spec(tmp_path, tiny_runs, learn_dir, tasks="[4]", seeds="[0]"))
    assert run_grid(spec, tmp_path / "local", workers=1, progress=False)["done"] == 2
    assert run_grid(spec, tmp_path / "ray", backend="ray", workers=1, progress=False)["done"] == 2
    local = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "local").glob("runs/*/result.json")}
    ray = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "ray").glob("runs/*/result.json")}
    assert local.keys() == ray.keys() and len(local) == 2
    for k in local:
        assert local[k].keys() == ray[k].keys()
        assert local[k]["steps"] == ray[k]["steps"] == 128
    with pytest.raises(ExtlearnError, match="no Ray cluster reachable"):
        run_grid(spec, tmp_path / "bad", backend="ray", address="127.0.0.1:1", progress=False)
    assert not (tmp_path / "bad").exists()


def test_spec_values_are_checked_against_the_run_fields(tmp_path, tiny_runs, learn_dir):
    """Every setting of a spec is a TrainArgs field, checked by its type: booleans are not
    numbers, a task given twice would train one folder twice."""
    cases = [
        (dict(tasks="[true]"), "tasks must hold integers only"),
        (dict(steps="true"), "steps must be an integer, not True"),
        (dict(tasks="[4, 4]"), "tasks holds a value twice"),
        (dict(lam='"lots"'), "lam must be a number, not 'lots'"),
        (dict(lam="nan"), "lam must be a finite number"),
        (dict(preset='"quick"'), "preset 'quick': expected one of learn, default, fast"),
        (dict(full_window="1"), "full_window must be a boolean, not 1"),
        (dict(seeds="[-1]"), r"\.toml: seed -1: expected an integer in 0..4,294,967,295"),
        (dict(out='"elsewhere"'), "unknown key"),
    ]
    for change, message in cases:
        with pytest.raises(ExtlearnError, match=message):
            load_spec(_spec(tmp_path, tiny_runs, learn_dir, **change))


def test_spec_settings_reach_every_run_and_old_grids_keep_their_hash(tmp_path, tiny_runs, learn_dir):
    import hashlib
    from dataclasses import asdict

    from extlearn.align.checkpoint import model_digest
    from extlearn.experiments.spec import run_id

    plain = load_spec(_spec(tmp_path, tiny_runs, learn_dir))
    # The hash as grids were hashed before settings became TrainArgs fields (their folders stay
    # valid), the reward models named by their content.
    later = ("learn_dir", "text", "phi_floor", "full_window", "phi_smooth", "shaping", "lam_fade",
             "milestone_threshold", "milestone_hold", "milestone_fpr", "normalize_advantage", "model_runtime",
             "shaping_obs", "death_cost", "phi_contrast", "contrast_k", "baseline_text")
    old = {k: v for k, v in plain.as_dict().items() if k not in later}
    old["form"] = old.pop("phi_scale")  # phi_scale's old name, which grid hashes keep
    old["align_models"] = {"learn": model_digest(tiny_runs["learn"])}
    assert old["align_models"]["learn"].startswith("sha256:")
    assert plain.digest() == hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()[:16]
    assert set(plain.runs()[0].identity()) == {"task", "reward", "align_model", "instruction", "steps", "seed",
                                               "preset", "lam", "form", "eval_steps"}
    tuned = load_spec(_spec(tmp_path, tiny_runs, learn_dir, phi_floor="0.5", full_window="true",
                            normalize_advantage="false", lam="0.3"))
    assert tuned.digest() != plain.digest()
    runs = tuned.runs()
    assert all(r.phi_floor == 0.5 and r.full_window and not r.normalize_advantage and r.lam == 0.3 for r in runs)
    assert {run_id(r) for r in runs}.isdisjoint(run_id(r) for r in plain.runs())
    none_ids = [run_id(r) for r in runs if r.reward == "none"]  # shaping settings do not make another ExtOnly run ...
    assert none_ids != [run_id(r) for r in plain.runs() if r.reward == "none"]  # ... but PPO's own settings do
    assert asdict(runs[0])["learn_dir"] == str(Path(learn_dir).resolve())


def test_control_kind_needs_no_model_and_runs_once_per_seed(tmp_path, tiny_runs, learn_dir):
    """A kind without a model or language (the random-phi control) needs no align_models entry,
    runs once per task and seed whatever the instructions, and keeps its shaping settings."""
    from extlearn.experiments.spec import run_id

    spec = load_spec(_spec(tmp_path, tiny_runs, learn_dir, rewards='["none", "random", "learn"]', instructions="[1, 2]",
                           lam="0.5"))
    runs = spec.runs()
    random = [r for r in runs if r.reward == "random"]
    assert len(runs) == 2 * 2 * (1 + 1 + 2) and len(random) == 4
    ident = random[0].identity()
    assert ident["align_model"] is None and ident["instruction"] is None and ident["lam"] == 0.5
    assert run_id(random[0]).startswith("t04-random-s0-")
    assert len({run_id(r) for r in runs}) == len(runs)


def test_own_words_as_the_instruction(tmp_path, tiny_runs, learn_dir):
    """A spec's text replaces the human instructions for the kinds that read one: one run per
    task and seed, its id says so, ExtOnly is the same run as without it; bad text is refused."""
    from extlearn.experiments.spec import run_id

    words = "climb down the ladder, then jump over the skull"
    plain = load_spec(_spec(tmp_path, tiny_runs, learn_dir, instructions="[1, 2]"))
    own = load_spec(_spec(tmp_path, tiny_runs, learn_dir, instructions="[1, 2]", text=f'"{words}"'))
    runs = own.runs()
    learn = [r for r in runs if r.reward == "learn"]
    assert len(learn) == 2 * 2 and all(r.text == words and r.identity()["instruction"] is None for r in learn)
    assert run_id(learn[0]).startswith("t04-learn-text-s0-")
    assert {run_id(r) for r in runs if r.reward == "none"} == {run_id(r) for r in plain.runs() if r.reward == "none"}
    assert "text" not in plain.runs()[0].identity()
    with pytest.raises(ExtlearnError, match="text: expected words"):
        load_spec(_spec(tmp_path, tiny_runs, learn_dir, text='"  "'))
    with pytest.raises(ExtlearnError, match="at most 500"):
        load_spec(_spec(tmp_path, tiny_runs, learn_dir, text='"' + "a" * 501 + '"'))


def test_another_tasks_instruction_is_a_control(tmp_path, tiny_runs, learn_dir):
    """``[instruction_tasks]``: each task's language runs read another task's human instruction
    (the wrong words for the task); the id says whose, ExtOnly and the hash of a grid without it
    stay as they were, the run is trained on those words; a table that does not name each task
    once, a task's own, or a kind that reads none is one line."""
    from extlearn.experiments.spec import run_id
    from extlearn.game.tasks import get_task, learn_files, task_instruction
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.train import Prepared

    plain_path = _spec(tmp_path, tiny_runs, learn_dir)
    plain = load_spec(plain_path)
    swapped_path = tmp_path / "swapped.toml"
    swapped_path.write_text(plain_path.read_text() + "[instruction_tasks]\n4 = 6\n6 = 4\n")
    swapped = load_spec(swapped_path)
    learn = [r for r in swapped.runs() if r.reward == "learn"]
    assert {(r.task, r.instruction_task) for r in learn} == {(4, 6), (6, 4)}
    assert run_id(next(r for r in learn if r.task == 4)).startswith("t04-learn-i1of06-s0-")
    assert {run_id(r) for r in swapped.runs() if r.reward == "none"} == {
        run_id(r) for r in plain.runs() if r.reward == "none"}
    assert "instruction_task" not in plain.runs()[1].identity() and "instruction_tasks" not in plain.as_dict()
    assert swapped.digest() != plain.digest()
    assert load_spec(plain_path).digest() == plain.digest()
    run = next(r for r in learn if r.task == 4)
    words = task_instruction(learn_files(learn_dir)[1], get_task(6), 1)
    assert Prepared(run, n_envs=1).instruction == words != task_instruction(learn_files(learn_dir)[1], get_task(4), 1)
    for table, says in (("4 = 6\n", "expected each task of the grid once"), ("4 = 4\n6 = 4\n", "its own task"),
                        ("4 = 99\n6 = 4\n", "unknown task 99"), ("4 = \"six\"\n6 = 4\n", "expected task id"),
                        ('"\u00b2" = 6\n6 = 4\n', "expected task id"),
                        ('4 = 6\n"04" = 11\n6 = 4\n', "expected task id")):
        swapped_path.write_text(plain_path.read_text() + "[instruction_tasks]\n" + table)
        with pytest.raises(ExtlearnError, match=says):
            load_spec(swapped_path)
    swapped_path.write_text(_spec(tmp_path, tiny_runs, learn_dir, text='"go left"').read_text()
                            + "[instruction_tasks]\n4 = 6\n6 = 4\n")
    with pytest.raises(ExtlearnError, match="instruction_tasks: not with text"):
        load_spec(swapped_path)
    swapped_path.write_text(_spec(tmp_path, tiny_runs, learn_dir, rewards='["none"]').read_text()
                            + "[instruction_tasks]\n4 = 6\n6 = 4\n")
    with pytest.raises(ExtlearnError, match="no reward kind of this grid reads an instruction"):
        load_spec(swapped_path)
    base = {"task": 4, "out": str(tmp_path / "r"), "learn_dir": str(learn_dir), "steps": 64}
    for change, says in (({"reward": "none", "instruction_task": 6}, "reward none reads no instruction"),
                         ({"reward": "learn", "instruction_task": 4}, "the run's own task"),
                         ({"reward": "learn", "instruction_task": 6, "text": "go left"}, "not with text")):
        with pytest.raises(ExtlearnError, match=says):
            TrainArgs(**base, **change).check()


@pytest.mark.parametrize("form", ["g", "./g", "deeper/still/g", "absolute"])
def test_a_grid_resumes_with_out_as_users_type_it(tmp_path, learn_dir, monkeypatch, capsys, form):
    """From a temporary current folder, ``--out`` as a one-part folder (its parent is "."), ``./NAME``,
    a deeper relative path and an absolute one: a grid killed after one run's last checkpoint (its
    result.json not yet written) resumes that run only; then report, pack, --reuse of the pack and
    rerun, every path typed the same way."""
    from extlearn.cli import main

    monkeypatch.chdir(tmp_path)
    out = str(tmp_path / "g") if form == "absolute" else form
    (tmp_path / "s.toml").write_text(f'name = "paths"\ntasks = [4]\nrewards = ["none"]\nseeds = [0, 1]\nsteps = 128\n'
                                     f'preset = "learn"\neval_steps = 0\nlearn_dir = "{learn_dir}"\n')
    run = ["experiments", "run", "s.toml", "--out", out, "--workers", "1", "--no-report"]
    assert main(run) == 0, capsys.readouterr().err
    first, second = sorted((Path(out) / "runs").iterdir())
    kept = (first / "result.json").stat().st_mtime_ns
    (second / "result.json").unlink()  # killed after its last checkpoint
    capsys.readouterr()
    assert main(run) == 0
    assert "2/2 runs done, 0 failed (ran 1 this time)" in capsys.readouterr().out
    assert (first / "result.json").stat().st_mtime_ns == kept
    assert json.loads((second / "result.json").read_text())["steps"] == 128
    assert main(["experiments", "report", out]) == 0 and (Path(out) / "report.html").is_file()
    assert main(["experiments", "pack", out, "--out", out + "-pack"]) == 0
    assert run_ids(out + "-pack") == [first.name, second.name]
    assert main([*run[:4], out + "-again", "--reuse", out + "-pack", "--no-report"]) == 0
    assert run_ids(out + "-again") == [first.name, second.name]
    capsys.readouterr()
    assert main(["experiments", "rerun", out + "-pack", first.name, "--out", out + "-rerun"]) == 0
    assert "reproduced" in capsys.readouterr().out


def test_a_damaged_grid_checkpoint_under_a_relative_out_is_named(tmp_path, learn_dir, monkeypatch, capsys):
    """``--out g`` from the current folder: a run whose checkpoint was damaged fails with one line
    naming the checkpoint and what to delete; deleting it, as the line says, lets the grid finish."""
    import shutil

    from extlearn.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(f'name = "paths"\ntasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 128\n'
                                     f'preset = "learn"\neval_steps = 0\nlearn_dir = "{learn_dir}"\n')
    run = ["experiments", "run", "s.toml", "--out", "g", "--workers", "1", "--no-report"]
    assert main(run) == 0
    (folder,) = (tmp_path / "g" / "runs").iterdir()
    (folder / "result.json").unlink()
    (folder / "checkpoint" / "policy.safetensors").write_bytes(b"junk")
    capsys.readouterr()
    assert main(run) == 1
    out, err = capsys.readouterr()
    assert "1/1 runs done" not in out and "1 failed" in out and "unexpected" not in err
    said = (folder / "error.txt").read_text().strip()
    assert said == (f"g/runs/{folder.name}/checkpoint: damaged checkpoint (SafetensorError: Error while deserializing "
                    "header: header too small); delete that folder to train this run again from step 0")
    assert not (folder / "result.json").exists()
    shutil.rmtree(folder / "checkpoint")
    assert main(run) == 0 and json.loads((folder / "result.json").read_text())["steps"] == 128
    assert not (folder / "error.txt").exists()
