"""Forks (extlearn/game/forks.py): one start, two goals; their env, runs, grid and measures."""

import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from extlearn.common.errors import ExtlearnError
from extlearn.experiments.forks import fork_summary, share, steering_values
from extlearn.experiments.spec import GridSpec, load_spec, run_id
from extlearn.experiments.stats import mean_interval
from extlearn.game.env import make_env
from extlearn.game.forks import FORKS, Fork, get_fork
from extlearn.game.solutions import load_solution, replay_solution
from extlearn.game.tasks import TASKS
from extlearn.rl.args import TrainArgs

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.unit
def test_a_forks_goals_share_one_start_and_have_solutions():
    assert set(FORKS) >= {"f1-2", "f4-5", "f7-8"}
    for fork in FORKS.values():
        a, b = fork.tasks()
        assert (a.start_file, a.start_room, a.start_xy) == (b.start_file, b.start_room, b.start_xy)
        assert a.goal_xy != b.goal_xy
        assert all(load_solution(g)["actions"] for g in fork.goals)
        assert fork.other(a.id) == b.id and fork.other(b.id) == a.id
    with pytest.raises(ExtlearnError, match=r"^fork x: unknown goal 99 \(a goal is one of LEARN's tasks, 1..15\)$"):
        Fork("x", (4, 99))
    with pytest.raises(ExtlearnError, match="^fork x: tasks 4 and 6 start from different states"):
        Fork("x", (4, 6))
    with pytest.raises(ExtlearnError, match="^unknown fork 'f9': expected one of f1-2, f4-5"):
        get_fork("f9")


@pytest.mark.parametrize("fork_id", list(FORKS))
def test_each_goals_solution_ends_the_forks_episode_at_that_goal(ckpt_dir, fork_id):
    """Replayed from the shared start in the fork's env, each goal's stored solution ends the episode
    with success at that goal, whichever goal the env is told (the reward does not say which)."""
    fork = FORKS[fork_id]
    for goal in fork.goals:
        for told in fork.goals:
            env_told = TASKS[told]
            rep = replay_solution(env_told, load_solution(goal), ckpt_dir, fork=fork_id)
            assert rep.success and rep.goal == goal, (fork_id, goal, told, rep.goal)
            assert TASKS[goal].reached(rep.rams[-1]) and not TASKS[fork.other(goal)].reached(rep.rams[-1])


def test_a_random_episode_reaches_no_goal_and_says_so(ckpt_dir):
    env = make_env(7, ckpt_dir, preset="learn", fork="f7-8")
    _, info = env.reset(seed=1)
    assert info["goal"] is None
    rng = np.random.default_rng(0)
    while True:
        _, reward, terminated, truncated, info = env.step(int(rng.integers(18)))
        if terminated or truncated:
            break
    assert not info["success"] and info["goal"] is None and reward == 0.0
    env.close()
    single = make_env(7, ckpt_dir, preset="learn")  # a single-goal env's info is as it was
    assert "goal" not in single.reset(seed=1)[1] and "goal" not in single.step(0)[4]
    single.close()


def test_a_fork_env_refuses_a_task_that_is_not_its_goal(ckpt_dir):
    with pytest.raises(ExtlearnError, match=r"^fork f4-5: its goals are tasks 4/5, not task 6 "):
        make_env(6, ckpt_dir, fork="f4-5")
    with pytest.raises(ExtlearnError, match="^fork f4-5: a fork needs the task it is told"):
        make_env(None, ckpt_dir, fork="f4-5")
    with pytest.raises(ExtlearnError, match="^unknown fork 'nope'"):
        make_env(4, ckpt_dir, fork="nope")


def _row(fork, reward, told, seed, training, final=None, task=None):
    f = FORKS[fork]
    counts = [dict(zip(map(str, f.goals), c, strict=True)) if c is not None else None for c in (training, final)]
    return {"fork": fork, "task": task or told or f.goals[0], "reward": reward, "instruction": 1, "seed": seed,
            "told": told, "training": counts[0], "final": counts[1]}


@pytest.mark.unit
def test_steering_and_instructed_share_arithmetic():
    """Steering = share of goal A told A - share of goal A told B, per seed: 1 where the words decide
    the goal, 0 where they do not matter, below 0 where the agent goes the other way."""
    f = FORKS["f4-5"]
    assert share({"4": 3, "5": 1}, 4) == 0.75 and share({"4": 0, "5": 0}, 4) is None and share(None, 4) is None
    cases = {  # kind: (told 4, told 5) success counts at goals (4, 5), both seeds alike
        "ext-learn": ((6, 0), (0, 9)),  # always where told: 1 - 0 = 1
        "oracle-progress": ((5, 5), (2, 2)),  # half and half either way: 0.5 - 0.5 = 0
        "learn": ((1, 3), (3, 1)),  # the other way: 0.25 - 0.75 = -0.5
    }
    rows = [_row("f4-5", "none", None, s, (3, 1), (2, 2)) for s in (0, 1)]
    for kind, (to_a, to_b) in cases.items():
        rows += [_row("f4-5", kind, 4, s, to_a, to_a) for s in (0, 1)]
        rows += [_row("f4-5", kind, 5, s, to_b, to_b) for s in (0, 1)]
    for kind, want in (("ext-learn", 1.0), ("oracle-progress", 0.0), ("learn", -0.5)):
        assert steering_values(rows, f, kind, "training") == ([want, want], 0)
    out = fork_summary(rows, mean_interval)
    per = out["per_fork"]["f4-5"]
    assert per["steering"]["ext-learn"]["final"] == {"mean": 1.0, "ci": [1.0, 1.0], "values": [1.0, 1.0], "seeds": 2,
                                                     "seeds_left_out": 0}
    assert per["steering"]["learn"]["training"]["mean"] == -0.5
    arms = per["arms"]
    assert list(arms)[:3] == ["none", "learn told 4", "learn told 5"]  # kinds in REWARD_KINDS order
    assert arms["none"]["training"]["instructed_share"]["mean"] == 0.75  # ExtOnly: its share of goal A
    assert arms["ext-learn told 5"]["final"]["instructed_share"]["mean"] == 1.0
    assert arms["learn told 5"]["training"]["instructed_share"]["mean"] == 0.25
    assert arms["learn told 4"]["training"]["successes"] == {"4": 2, "5": 6}
    # a seed without a success on one side is left out, and counted
    gap = rows + [_row("f4-5", "ext-learn", 4, 2, (0, 0)), _row("f4-5", "ext-learn", 5, 2, (0, 3))]
    assert steering_values(gap, f, "ext-learn", "training") == ([1.0, 1.0], 1)
    # pooled: the mean of the forks' means, interval over forks; the rule needs 3 forks above 0
    def counts(k, g, s):  # told A: all at A; told B: half at A, then a quarter: steering .5, .5, .75
        return (4, 0) if g == FORKS[k].goals[0] else (1, 1) if s < 2 else (1, 3)

    more = rows + [_row(k, "ext-learn", g, s, counts(k, g, s), counts(k, g, s))
                   for k in ("f1-2", "f7-8") for g in FORKS[k].goals for s in (0, 1, 2)]
    pooled = fork_summary(more, mean_interval)["pooled"]["steering"]["ext-learn"]["final"]
    assert pooled["mean"] == pytest.approx((1.0 + 2 * (0.5 + 0.5 + 0.75) / 3) / 3) and pooled["forks_above_0"] == 3
    assert pooled["ci"][0] < pooled["mean"] < pooled["ci"][1]
    rule = fork_summary(more, mean_interval)["rule"]
    assert rule["ext-learn"]["met"] and not rule["learn"]["met"]


@pytest.mark.unit
def test_a_fork_run_id_is_its_own_and_old_run_ids_do_not_move():
    plain = TrainArgs(task=4, out="", reward="none", steps=50_000, seed=0, preset="fast", learn_dir="x")
    assert run_id(plain) == "t04-none-s0-e8a302552a" and "fork" not in plain.identity()
    told = TrainArgs(task=4, out="", reward="none", steps=50_000, seed=0, preset="fast", learn_dir="x", fork="f4-5")
    assert told.identity() == {**plain.identity(), "fork": "f4-5"}
    assert run_id(told).startswith("t04-f4-5-none-s0-") and run_id(told) != run_id(plain)
    ext = TrainArgs(task=5, out="", reward="ext-learn", align_model="/r", learn_dir="x", fork="f4-5")
    assert run_id(ext).startswith("t05-f4-5-ext-learn-i1-s0-")
    plain_grid = GridSpec(tasks=[4], rewards=["none"], seeds=[0], steps=64)
    assert "forks" not in plain_grid.as_dict()  # and not in its hash: grids of tasks keep theirs


@pytest.mark.unit
def test_bad_fork_settings_are_one_line():
    for kw, message in [(dict(task=6, fork="f4-5"), r"^fork f4-5: its goals are tasks 4/5, not task 6 \("),
                        (dict(task=4, fork="f9"), r"^run settings: fork 'f9': expected one of f1-2, f4-5, f7-8"),
                        (dict(task=4, fork="f4-5", reward="ext-learn", align_model="/r", instruction_task=5),
                         "^instruction_task is a wrong-words control; not with fork")]:
        with pytest.raises(ExtlearnError, match=message) as e:
            TrainArgs(out="", learn_dir="x", **kw).check()
        assert "\n" not in str(e.value)


def _fork_spec(tmp_path, learn_dir, **change) -> Path:
    body = {"name": '"forks"', "forks": '["f4-5", "f7-8"]', "rewards": '["none", "oracle-progress"]',
            "seeds": "[0, 1]", "steps": "1000", "preset": '"learn"', "eval_steps": "100", "learn_dir": f'"{learn_dir}"'}
    body.update(change)
    path = tmp_path / "forks.toml"
    path.write_text("\n".join(f"{k} = {v}" for k, v in body.items() if v is not None) + "\n")
    return path


def test_a_fork_grid_runs_each_arm_and_refuses_bad_forks_in_one_line(tmp_path, learn_dir):
    spec = load_spec(_fork_spec(tmp_path, learn_dir))
    assert spec.tasks == [4, 5, 7, 8] and spec.size() == len(spec.runs()) == 2 * 2 * (1 + 2)
    runs = spec.runs()
    assert {(r.fork, r.reward, r.task) for r in runs} == {
        ("f4-5", "none", 4), ("f4-5", "oracle-progress", 4), ("f4-5", "oracle-progress", 5),
        ("f7-8", "none", 7), ("f7-8", "oracle-progress", 7), ("f7-8", "oracle-progress", 8)}
    assert spec.as_dict()["forks"] == ["f4-5", "f7-8"]
    for change, message in [({"tasks": "[4, 5, 6, 7, 8]"}, "tasks: task 6 is a single-goal task, a goal of none"),
                            ({"forks": '["f4-5", 6]'}, "forks: 6 is a task, not a fork"),
                            ({"forks": '["f4-5", "f99"]'}, "forks: unknown fork 'f99'"),
                            ({"forks": "[]"}, "forks must be a non-empty list of fork ids"),
                            ({"forks": '["f4-5", "f4-5"]'}, "forks holds a fork twice"),
                            ({"text": '"go left"', "rewards": '["ext-learn"]'}, "text: not with forks")]:
        with pytest.raises(ExtlearnError, match=message) as e:
            load_spec(_fork_spec(tmp_path, learn_dir, **change))
        assert "\n" not in str(e.value) and str(e.value).startswith(str(tmp_path / "forks.toml"))
    # from the command line: one line, and no grid folder written
    bad = _fork_spec(tmp_path, learn_dir, tasks="[4, 5, 6, 7, 8]")
    done = subprocess.run([sys.executable, "-m", "extlearn", "experiments", "run", str(bad), "--out",
                           str(tmp_path / "grid")], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "task 6 is a single-goal task" in done.stderr and not (tmp_path / "grid").exists()


def _write_run(grid: Path, args: TrainArgs, training: tuple[int, int], final: tuple[int, int]) -> None:
    """A finished fork run as training writes it: config, episode records with goal, result."""
    from extlearn.rl.metrics import auc
    from extlearn.rl.records import RESULT_VERSION

    fork = FORKS[args.fork]
    folder = grid / "runs" / run_id(args)
    folder.mkdir(parents=True)
    eps = [{"step": 10 * (i + 1), "success": goal is not None, "length": 10, "env_return": float(goal is not None),
            "language_return": 0.0, "lethal_touches": 0, "goal": goal}
           for i, goal in enumerate([fork.goals[0]] * training[0] + [fork.goals[1]] * training[1] + [None] * 3)]
    (folder / "config.json").write_text(json.dumps({"version": RESULT_VERSION, "identity": args.identity(),
                                                    "args": asdict(args)}))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in eps))
    by_goal = dict(zip(map(str, fork.goals), final, strict=True))
    result = {"version": RESULT_VERSION, "identity": args.identity(), "steps": args.steps, "episodes": len(eps),
              "successes": sum(training), "auc": auc([e["step"] for e in eps], [e["success"] for e in eps], args.steps),
              "final_successes": sum(final), "eval": {"steps": 100, "episodes": 9, "successes": sum(final),
                                                      "successes_by_goal": by_goal},
              "successes_by_goal": dict(zip(map(str, fork.goals), training, strict=True))}
    (folder / "result.json").write_text(json.dumps(result))


def test_a_fork_grids_summary_and_report(tmp_path, learn_dir):
    """The measures from the stored records of a (hand-made) fork grid: in summary.json and the report."""
    from extlearn.experiments.report import write_report
    from extlearn.experiments.runner import prepare_grid
    from extlearn.experiments.stats import summarize

    spec = load_spec(_fork_spec(tmp_path, learn_dir))
    grid = tmp_path / "grid"
    prepare_grid(spec, grid)
    for args in spec.runs():
        a = FORKS[args.fork].goals[0]
        told_a = args.task == a
        _write_run(grid, args, (4, 1) if told_a else (1, 4), (3, 0) if told_a else (0, 2 + args.seed))
    s = summarize(grid)
    forks = s["forks"]
    assert s["expected_runs"] == 12 and sum(s["runs"].values()) == 12
    for fork in ("f4-5", "f7-8"):
        steer = forks["per_fork"][fork]["steering"]["oracle-progress"]
        assert steer["training"]["values"] == [pytest.approx(0.6), pytest.approx(0.6)]  # 4/5 - 1/5
        assert steer["final"]["values"] == [1.0, 1.0]
        assert forks["per_fork"][fork]["arms"]["none"]["final"]["instructed_share"]["mean"] == 1.0
    assert forks["pooled"]["steering"]["oracle-progress"]["final"]["forks"] == 2
    assert not forks["rule"]["oracle-progress"]["met"]  # two forks: fewer than the rule's three
    assert len(forks["runs"]) == 12
    page = write_report(grid).read_text()
    assert "Forks: does the agent go where it is told?" in page and "Fork 4/5 (f4-5)" in page
    assert (grid / "fig_fork_shares.png").is_file()
    assert json.loads((grid / "summary.json").read_text())["forks"]["rule"] == forks["rule"]


def test_a_short_fork_run_records_the_goal_of_each_episode(learn_dir, tmp_path):
    """A real PPO run on fork 1/2 (random play there dies within a few dozen steps, so episodes end),
    told goal 2 with the oracle toward it."""
    from extlearn.rl.records import read_config, read_episodes
    from extlearn.rl.train import train

    out = tmp_path / "run"
    args = TrainArgs(task=2, fork="f1-2", reward="oracle-progress", out=str(out), steps=64, eval_steps=100,
                     learn_dir=str(learn_dir))
    r = train(args, progress=False)
    eps = read_episodes(out / "episodes.jsonl")
    assert eps and all("goal" in e and (e["goal"] is not None) == e["success"] for e in eps)
    assert set(eps[0]) == {"step", "success", "length", "env_return", "language_return", "lethal_touches", "goal"}
    assert set(r["successes_by_goal"]) == {"1", "2"} and set(r["eval"]["successes_by_goal"]) == {"1", "2"}
    assert sum(r["eval"]["successes_by_goal"].values()) == r["eval"]["successes"]
    assert read_config(out)["identity"]["fork"] == "f1-2" and r["identity"]["fork"] == "f1-2"
    with pytest.raises(ExtlearnError, match="^fork f1-2: its goals are tasks 1/2, not task 4"):
        train(TrainArgs(task=4, fork="f1-2", out=str(tmp_path / "bad"), steps=64, learn_dir=str(learn_dir)))
    assert not (tmp_path / "bad").exists()
