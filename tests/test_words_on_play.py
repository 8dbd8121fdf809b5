"""Words on play (issue 42, item 1): each step's window scored under every task's instruction, on
the same frames. The arithmetic by hand; a real tiny model, whose own column is shaping diagnose's
phi and every other column the phi of a potential built for that instruction alone; and a model
that ignores its text, which must score exactly a half (and rank in the middle)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from extlearn.game.tasks import TASKS, learn_files, task_instruction
from extlearn.shaping import words as W
from extlearn.shaping.diagnose import Settings, rollouts
from extlearn.shaping.words import ranks, siblings, summarize_words, task_words, wins, words_row

IDS = list(TASKS)
SHORT = Settings(epsilons=(0.0, 1.0), rollouts=1, max_steps=40)  # task 4's solution (29 steps), then random play

# own instruction in column 0: beats 1 / ties 2; loses 1 / beats 2; ties both; beats 1 / loses 2
SCORES = np.array([[0.9, 0.1, 0.9], [0.2, 0.5, 0.1], [0.0, 0.0, 0.0], [0.6, 0.3, 0.7]])
PROGRESS = np.array([0.9, 0.8, 0.1, 0.75])  # near the goal (>= 0.7): steps 0, 1 and 3


def two_epsilons(scores, progress):
    return {0.0: {"scores": scores[:2], "progress": progress[:2]},
            1.0: {"scores": scores[2:], "progress": progress[2:]}}


@pytest.mark.unit
def test_win_rate_rank_and_never_fires_by_hand():
    assert wins(SCORES, 0)[1:].tolist() == [2.5 / 4, 2 / 4] and np.isnan(wins(SCORES, 0)[0])
    assert ranks(SCORES, 0).tolist() == [1.5, 2.0, 2.0, 2.0]  # 1 + above + half the ties
    # over the same steps the mean rank is K - (K - 1) * win
    assert ranks(SCORES, 0).mean() == pytest.approx(3 - 2 * np.nanmean(wins(SCORES, 0)))
    assert np.isnan(wins(SCORES[:0], 0)).all()
    row = words_row(4, [4, 5, 8], two_epsilons(SCORES, PROGRESS))  # task 4: its fork sibling is task 5
    assert row["steps"] == 4 and row["near_steps"] == 3
    assert row["win"] == pytest.approx((0.625 + 0.5) / 2) and row["own_rank"] == pytest.approx(1.875)
    assert row["win_near"] == pytest.approx((2 / 3 + 0.5) / 2) and row["own_rank_near"] == pytest.approx(5.5 / 3)
    assert row["siblings"] == [{"task": 5, "win": 0.625, "win_near": pytest.approx(2 / 3),
                                "mean_near": pytest.approx(0.3)}]
    assert [a["task"] for a in row["against"]] == [5, 8] and row["against"][1]["win_near"] == 0.5
    assert row["mean_own_near"] == pytest.approx(1.7 / 3) and row["best_other_near"]["task"] == 8
    assert row["never_fires_near_goal"] is False
    assert row["per_epsilon"]["0"] == {"steps": 2, "win": pytest.approx(0.625), "own_rank": pytest.approx(1.75)}
    assert row["per_epsilon"]["1"]["win"] == pytest.approx(0.5)
    # the own words at or below NEVER_FIRES at every near-goal step, others above: never fires
    quiet = SCORES.copy()
    quiet[[0, 1, 3], 0] = [W.NEVER_FIRES, 0.0, W.NEVER_FIRES / 2]
    assert words_row(4, [4, 5, 8], two_epsilons(quiet, PROGRESS))["never_fires_near_goal"] is True
    far = words_row(4, [4, 5, 8], two_epsilons(SCORES, PROGRESS * 0))  # no near-goal step: nothing to say
    assert far["never_fires_near_goal"] is None and far["win_near"] is None and far["best_other_near"] is None


@pytest.mark.unit
def test_summary_over_tasks_and_the_forks_from_the_table():
    assert {frozenset((t, *siblings(t))) for t in TASKS if siblings(t)} == {
        frozenset(p) for p in ((1, 2), (4, 5), (7, 8), (11, 12))}
    assert siblings(3) == () and siblings(5) == (4,)
    ids = [4, 5, 8]
    deaf = np.zeros((4, 3))  # every instruction the same score: a half, the middle rank, never firing
    last = np.array([[0.2, 0.9, 0.1]] * 4)  # task 8's own words (column 2) always below the others
    rows = [words_row(4, ids, two_epsilons(SCORES, PROGRESS)), words_row(5, ids, two_epsilons(deaf, PROGRESS)),
            words_row(8, ids, two_epsilons(last, PROGRESS * 0))]
    assert rows[1]["win"] == 0.5 and rows[1]["own_rank"] == 2.0 and rows[1]["never_fires_near_goal"] is True
    assert rows[2]["win"] == 0.0 and rows[2]["own_rank"] == 3.0 and rows[2]["siblings"] == []  # 7 is not among ids
    s = summarize_words(rows)
    assert s["tasks"] == [4, 5, 8] and s["median_win"] == 0.5
    assert s["median_win_near"] == pytest.approx((7 / 12 + 0.5) / 2)
    assert s["mean_own_rank"] == pytest.approx((1.875 + 2 + 3) / 3)
    assert s["never_fire_near_goal"] == [5] and s["no_near_goal_steps"] == [8]
    assert [(d["task"], d["sibling"]) for d in s["sibling_directions"]] == [(4, 5), (5, 4)]
    assert s["min_sibling_win_near"] == 0.5
    assert s["targets_met"] == {"median_win": False, "median_win_near": False, "mean_own_rank": True,
                                "none_never_fires": False, "sibling_win_near": False}
    report = W.words_report(rows[:1] + rows[2:], SHORT)  # tasks 4 and 8: the tuning group, and all
    assert set(report) == {"tuning", "all", "settings"} and report["tuning"]["tasks"] == [4, 8]
    assert "per_task" not in report["tuning"] and len(report["all"]["per_task"]) == 2
    assert report["settings"] == {"epsilons": [0.0, 1.0], "rollouts": 1, "max_steps": 40, "seed": 0,
                                  "instruction": 1}


def instructions(learn_dir) -> list[str]:
    return [task_instruction(learn_files(learn_dir)[1], TASKS[t], 1) for t in IDS]


def test_every_instruction_is_scored_on_the_same_frames(tiny_runs, learn_dir):
    """Column j of words on play is the phi of a potential built for instruction j alone, along
    the same rollouts: the same windows, each scored under its own words. The own column is
    `shaping diagnose`'s phi. LEARN's potential (action frequencies) too."""
    from extlearn.align.run import AlignmentRun
    from extlearn.shaping.potentials import load_potential

    ckpt_dir, _ = learn_files(learn_dir)
    texts = instructions(learn_dir)
    for kind, words in (("ext-learn", W.ExtLearnWords), ("learn", W.LearnWords)):
        pot = words(AlignmentRun.load(tiny_runs[kind]), texts, IDS.index(4))
        rolls = rollouts(TASKS[4], ckpt_dir, pot, SHORT, scores=lambda p=pot: p.step_scores[0])
        for r in rolls.values():
            assert r["scores"].shape == (len(r["phi"]), 15) and np.array_equal(r["scores"][:, 3], r["phi"])
        assert np.ptp(rolls[0.0]["scores"], axis=1).max() > 0  # the untrained model reads its words a little
        for j in (3, 4, 9):  # its own (task 4), its fork sibling (5), another (10)
            alone = rollouts(TASKS[4], ckpt_dir, load_potential(kind, tiny_runs[kind], texts[j]), SHORT)
            for eps in SHORT.epsilons:
                np.testing.assert_allclose(rolls[eps]["scores"][:, j], alone[eps]["phi"], atol=1e-5,
                                           err_msg=f"{kind}, instruction of task {IDS[j]}, epsilon {eps}")


def test_a_model_that_ignores_its_text_wins_a_half(tiny_runs, learn_dir, tmp_path):
    """The real tiny Ext-LEARN with its text input zeroed (use_text false): every instruction gets
    the same score on a window, so the own words win exactly a half and rank exactly 8 of 15.
    Scored on other frames, or with the own column apart, they would not tie."""
    import shutil

    run = tmp_path / "deaf"
    shutil.copytree(tiny_runs["ext-learn"], run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["model_config"]["use_text"] = False
    (run / "config.json").write_text(json.dumps(cfg))
    rows = W.words_on_play("ext-learn", run, learn_dir, [4], SHORT)
    (row,) = rows
    assert row["near_steps"] > 0 and row["steps"] > row["near_steps"]
    assert row["win"] == 0.5 and row["own_rank"] == 8.0 and row["win_near"] == 0.5 and row["own_rank_near"] == 8.0
    assert row["siblings"] == [{"task": 5, "win": 0.5, "win_near": 0.5, "mean_near": row["mean_own_near"]}]
    assert all(e["win"] == 0.5 for e in row["per_epsilon"].values())
    s = summarize_words(rows)
    assert s["median_win"] == 0.5 and s["mean_own_rank"] == 8.0 and s["targets_met"]["median_win"] is False
    # the same model reading its words: not a tie everywhere
    assert W.words_on_play("ext-learn", tiny_runs["ext-learn"], learn_dir, [4], SHORT)[0]["win"] != 0.5


class _Fake:
    """Scores for 15 instructions from one potential's phi: every instruction alike (ignores the
    words), or the own one above the others (reads them)."""

    def __init__(self, base, own: int, reads: bool):
        self.base, self.own, self.reads = base, own, reads
        self.n_envs, self.needs_screens = 1, base.needs_screens

    def reset(self, i):
        self.base.reset(i)

    def step(self, actions, infos):
        phi = self.base.step(actions, infos)
        self.step_scores = np.repeat(phi[:, None], 15, 1) - 0.01 * self.reads
        self.step_scores[:, self.own] = phi
        return phi


def test_words_on_play_tells_a_scorer_that_reads_its_words_from_one_that_does_not(ckpt_dir):
    from extlearn.shaping.potentials import load_potential

    def row(kind, reads):
        base = load_potential(kind, None, "", task=4, ckpt_dir=ckpt_dir)
        return task_words(4, ckpt_dir, _Fake(base, IDS.index(4), reads), IDS, SHORT)

    reads, deaf, silent = row("oracle-progress", True), row("oracle-progress", False), row("none", False)
    assert reads["win"] == 1.0 and reads["own_rank"] == 1.0 and reads["win_near"] == 1.0
    assert reads["siblings"][0]["win_near"] == 1.0 and reads["never_fires_near_goal"] is False
    assert deaf["win"] == 0.5 and deaf["own_rank"] == 8.0 and deaf["never_fires_near_goal"] is False
    assert silent["never_fires_near_goal"] is True and silent["win"] == 0.5  # phi 0 everywhere
    assert summarize_words([reads])["targets_met"] == {"median_win": True, "median_win_near": True,
                                                       "mean_own_rank": True, "none_never_fires": True,
                                                       "sibling_win_near": True}


def test_words_on_play_on_the_command_line(tiny_runs, learn_dir):
    import subprocess
    import sys

    base = [sys.executable, "-m", "extlearn", "shaping", "diagnose", "--learn-dir", str(learn_dir), "--task", "8",
            "--epsilon", "0", "--max-steps", "20", "--against-tasks"]
    p = subprocess.run(base + ["--align-model", str(tiny_runs["learn"]), "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["reward"] == "learn" and out["all"]["tasks"] == [8] and out["settings"]["instruction"] == 1
    (row,) = out["all"]["per_task"]
    assert row["task"] == 8 and [s["task"] for s in row["siblings"]] == [7] and len(row["against"]) == 14
    p = subprocess.run(base + ["--align-model", str(tiny_runs["learn"])], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.startswith("task  8: own words win ") and "of 15" in p.stdout
    for bad, match in ((["--reward", "random"], "words on play compares instructions"),
                       (["--align-model", str(tiny_runs["learn"]), "--text", "go left"], "--text: --against-tasks")):
        p = subprocess.run(base + bad, capture_output=True, text=True)
        assert p.returncode == 2 and match in p.stderr and len(p.stderr.strip().splitlines()) == 1, (bad, p.stderr)


def test_align_eval_words_on_play_by_task_split_and_checked_first(tiny_runs, learn_dir, tmp_path, monkeypatch,
                                                                   capsys):
    """`align eval --words-on-play`'s part, by the RL task split; without LEARN's files it is
    refused before the evaluation reads --data (which is not there)."""
    import argparse

    from extlearn.cli import main
    from extlearn.cli.align import words_on_play
    from extlearn.game.tasks import TUNING_TASKS

    out = words_on_play(argparse.Namespace(run=str(tiny_runs["learn"])), learn_dir,
                        Settings(epsilons=(0.0,), max_steps=20), TUNING_TASKS)
    assert set(out) == {"tuning", "all", "settings"} and out["tuning"]["tasks"] == [4, 8]
    assert [d["sibling"] for d in out["tuning"]["sibling_directions"]] == [5, 7]
    monkeypatch.delenv("EXTLEARN_LEARN_DIR", raising=False)
    assert main(["align", "eval", str(tiny_runs["learn"]), "--words-on-play", "--data", str(tmp_path / "no")]) == 2
    assert "--words-on-play needs --learn-dir" in capsys.readouterr().err
