"""The RAM oracle's potentials and the shaping forms (issue 23): real emulator, real solutions."""

import json

import numpy as np
import pytest
from conftest import phi_along

from extlearn.common.errors import ExtlearnError
from extlearn.game.env import make_env, replay_preset
from extlearn.game.solutions import load_solution
from extlearn.shaping import LanguageShaping, ShapingConfig, load_potential
from extlearn.shaping.shaping import _Shaper


class Given:
    """A potential for one env whose phi, step by step, is given."""

    n_envs, needs_screens = 1, False

    def __init__(self, values):
        self.values = iter(values)

    def reset(self, i):
        pass

    def step(self, actions, infos):
        return np.array([next(self.values)], dtype=np.float32)


def _solution_phi(kind, ckpt_dir, task=7, shaping="potential", lam=1.0):
    pot = load_potential(kind, None, "", task=task, ckpt_dir=ckpt_dir)
    rec = load_solution(task)
    env = LanguageShaping(make_env(task, ckpt_dir, replay_preset(rec["frameskip"], rec["noops"])), pot,
                          ShapingConfig(lam=lam, shaping=shaping))
    env.reset(seed=0)
    phi, lang = [], []
    for a in rec["actions"]:
        *_, term, trunc, info = env.step(a)
        phi.append(info["phi"])
        lang.append(info["lang_reward"])
        if term or trunc:
            break
    return np.array(phi), np.array(lang), info


def test_oracle_progress_rises_along_the_solution_to_one(ckpt_dir):
    """Along the stored solution the oracle's phi climbs to 1 (kept form: not zeroed at the goal)."""
    phi, _, info = _solution_phi("oracle-progress", ckpt_dir, shaping="kept")
    assert info["success"] and phi[-1] == pytest.approx(1.0)
    assert np.all(np.diff(phi) >= -0.06) and phi[len(phi) // 2] < 0.8
    mil, _, _ = _solution_phi("oracle-milestones", ckpt_dir, shaping="kept")
    assert set(np.round(mil, 6)) <= {0.0, 0.25, 0.5, 0.75, 1.0} and mil[-1] == 1.0
    assert np.all(mil <= phi + 1e-6)


def test_oracle_reads_room_and_condition(ckpt_dir):
    pot = load_potential("oracle-progress", None, "", task=7, ckpt_dir=ckpt_dir)
    goal = {"room": 10, "x": 13, "y": 235}
    with_item = pot.step([0], [{**goal, "condition_met": True}])[0]
    without = pot.step([0], [{**goal, "condition_met": False}])[0]
    other_room = pot.step([0], [{**goal, "room": 3, "condition_met": True}])[0]
    # task 7's item lies by the goal (picked up at solution step 18 of 19): only the last two
    # waypoints have it, so the goal without it scores the last waypoint without it
    assert with_item == 1.0 and without == pytest.approx(17 / 19) and other_room == 0.0
    with pytest.raises(ExtlearnError, match="needs the task"):
        load_potential("oracle-progress", None, "")
    with pytest.raises(ExtlearnError, match="reads no alignment run"):
        load_potential("oracle-progress", ckpt_dir, "", task=7, ckpt_dir=ckpt_dir)


def test_ratchet_pays_each_new_high_once_and_keeps_the_success(ckpt_dir):
    phi, lang, info = _solution_phi("oracle-progress", ckpt_dir, shaping="ratchet", lam=0.5)
    assert info["success"] and np.all(lang >= 0)
    assert lang.sum() == pytest.approx(0.5 * np.maximum.accumulate(phi).max())  # = lambda * the episode's high
    assert info["episode_returns"]["language"] == pytest.approx(lang.sum())


def test_arrive_on_the_emulator_keeps_a_success_and_pays_back_a_fall(ckpt_dir):
    """With the RAM oracle: along task 7's stored solution arrive pays what kept pays; on task 14,
    where a random player falls from the ledge through the goal's height and dies, kept pays about
    +0.9 for the fall and arrive about nothing."""
    from extlearn.shaping.trace import play

    _, kept, _ = _solution_phi("oracle-progress", ckpt_dir, shaping="kept")
    _, arrive, info = _solution_phi("oracle-progress", ckpt_dir, shaping="arrive")
    assert info["success"]
    np.testing.assert_allclose(arrive, kept)

    def fall(form):
        pot = load_potential("oracle-progress", None, "", task=14, ckpt_dir=ckpt_dir)
        return play(14, ckpt_dir, pot, None, seed=0, max_steps=300, shaping=ShapingConfig(shaping=form))

    k, a = fall("kept"), fall("arrive")
    assert not k.success and len(k.phi) < 300  # a lost life ended it
    assert k.lang.sum() > 0.8 and abs(a.lang.sum()) < 0.1
    np.testing.assert_allclose(a.lang[:-1], k.lang[:-1])


@pytest.mark.unit
def test_forms_on_a_made_up_phi():
    """Each form, step by step, on one env whose phi is given: potential and kept differ only at
    the terminal step; ratchet pays rises above the episode's high; milestone pays lambda once
    per episode after `hold` steps at or above the threshold."""

    phis = [0.2, 0.6, 0.4, 0.7, 0.7, 0.3, 0.8]
    end = [False] * 6 + [True]

    def run(cfg):
        s = _Shaper(Given(phis), cfg)
        s.reset(0)
        out = [s.step([0.0], [e], [False], [0], [{}])[0] for e in end]
        return np.array(out)

    g, lam = 0.9, 2.0
    pot = run(ShapingConfig(lam, g, "potential"))
    kept = run(ShapingConfig(lam, g, "kept"))
    want = lam * (g * np.array(phis) - np.array([0.0] + phis[:-1]))
    np.testing.assert_allclose(kept, want, rtol=1e-6)
    np.testing.assert_allclose(pot[:-1], want[:-1], rtol=1e-6)
    assert pot[-1] == pytest.approx(lam * (0 - 0.3))
    np.testing.assert_allclose(run(ShapingConfig(lam, g, "ratchet")), lam * np.array([0.2, 0.4, 0, 0.1, 0, 0, 0.1]),
                               atol=1e-6)
    np.testing.assert_allclose(run(ShapingConfig(lam, g, "milestone", milestone_threshold=0.6, milestone_hold=2)),
                               [0, 0, 0, 0, lam, 0, 0])
    np.testing.assert_allclose(run(ShapingConfig(lam, g, "milestone", milestone_threshold=0.6)),
                               [0, lam, 0, 0, 0, 0, 0])


@pytest.mark.unit
def test_arrive_keeps_phi_at_the_goal_and_the_time_limit_and_pays_it_back_at_a_death():
    """The arrive form: kept's terms at a success or a truncation, potential's (or -death_cost) at
    a lost life; so a success sums to about lambda * phi_T and a death to about -lambda * cost."""

    phis = [0.2, 0.6, 0.4, 0.8]
    g, lam = 0.99, 2.0

    def run(cfg, how):  # how the episode ends: success, death or time (a truncation)
        s = _Shaper(Given(phis), cfg)
        s.reset(0)
        n = len(phis)
        out = [s.step([float(how == "success" and k == n - 1)], [how != "time" and k == n - 1],
                      [how == "time" and k == n - 1], [0], [{"success": how == "success" and k == n - 1}])[0]
               for k in range(n)]
        return np.array(out) - np.array([0.0] * (n - 1) + [float(how == "success")])  # the language term alone

    kept = {h: run(ShapingConfig(lam, g, "kept"), h) for h in ("success", "death", "time")}
    arrive = {h: run(ShapingConfig(lam, g, "arrive"), h) for h in ("success", "death", "time")}
    np.testing.assert_allclose(arrive["success"], kept["success"], rtol=1e-6)
    np.testing.assert_allclose(arrive["time"], kept["time"], rtol=1e-6)
    np.testing.assert_allclose(arrive["death"][:-1], kept["death"][:-1], rtol=1e-6)
    assert arrive["death"][-1] == pytest.approx(lam * (0 - 0.4))  # everything banked is paid back
    assert arrive["success"].sum() == pytest.approx(lam * 0.8, abs=0.05)
    assert abs(arrive["death"].sum()) < 0.05 and kept["death"].sum() == pytest.approx(lam * 0.8, abs=0.05)
    cost = run(ShapingConfig(lam, g, "arrive", death_cost=0.25), "death")
    assert cost[-1] == pytest.approx(lam * (g * -0.25 - 0.4))
    np.testing.assert_allclose(run(ShapingConfig(lam, g, "arrive", death_cost=0.25), "success"), kept["success"],
                               rtol=1e-6)


@pytest.mark.unit
@pytest.mark.parametrize("bad, match", [
    ({"shaping": "sparse"}, "shaping 'sparse': expected one of potential, kept, arrive"),
    ({"lam": -1.0}, r"lam -1.0: expected a number in 0..1000"),
    ({"lam": 1e6}, r"lam 1000000.0: expected a number in 0..1000"),  # the range rl train and specs give lambda
    ({"lam": float("nan")}, "lam must be a finite number"),
    ({"shaping": "arrive", "death_cost": 1.5}, r"death_cost 1.5: expected a number in 0..1"),
    ({"shaping": "kept", "death_cost": 0.1}, r"death_cost set for the arrive form only \(shaping = arrive\), not kept"),
    ({"milestone_hold": 3}, "milestone_hold set for the milestone form only"),
    ({"shaping": "milestone", "milestone_threshold": 0.0}, r"milestone_threshold 0.0: expected a number in \(0, 1\]"),
    ({"shaping": "milestone", "milestone_threshold": float("nan")}, "milestone_threshold must be a finite"),
    ({"shaping": "milestone", "milestone_hold": 0}, "milestone_hold 0: expected a whole number of steps"),
    ({"fade": -1}, "fade -1: expected"),
])
def test_bad_shaping_configs_are_refused(bad, match):
    with pytest.raises(ExtlearnError, match=match):
        ShapingConfig(**bad)


@pytest.mark.unit
def test_kept_form_is_the_old_zero_at_termination_false():
    """Runs and grids made with zero_at_termination = false are the kept form's: same ids, and
    old records and specs still read."""
    from extlearn.experiments.spec import run_id
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.records import args_from_dict

    kept = TrainArgs(task=4, out="", reward="random", shaping="kept")
    assert kept.identity()["zero_at_termination"] is False and "shaping" not in kept.identity()
    old = args_from_dict({"task": 4, "out": "", "reward": "random", "zero_at_termination": False})
    assert old.shaping == "kept" and run_id(old) == run_id(kept)
    assert args_from_dict({"task": 4, "out": "", "zero_at_termination": True}).shaping == "potential"
    assert "shaping" not in TrainArgs(task=4, out="", reward="random").identity()
    rat = TrainArgs(task=4, out="", reward="oracle-progress", shaping="ratchet")
    assert rat.identity()["shaping"] == "ratchet" and run_id(rat) != run_id(kept)
    arr = TrainArgs(task=4, out="", reward="oracle-progress", shaping="arrive")
    assert arr.identity()["shaping"] == "arrive" and "death_cost" not in arr.identity()
    cost = TrainArgs(task=4, out="", reward="oracle-progress", shaping="arrive", death_cost=0.1)
    assert cost.identity()["death_cost"] == 0.1 and run_id(cost) != run_id(arr)
    with pytest.raises(ExtlearnError, match="kept form"):
        args_from_dict({"task": 4, "out": "", "zero_at_termination": False, "shaping": "ratchet"})


@pytest.mark.unit
@pytest.mark.parametrize("bad, match", [
    ({"reward": "none", "shaping": "ratchet"}, "reward none adds no shaping term"),
    ({"reward": "random", "milestone_hold": 3}, "for the milestone form only"),
    ({"reward": "random", "shaping": "milestone", "milestone_threshold": 1.5}, r"expected a number in \(0, 1\]"),
    ({"reward": "oracle-progress", "align_model": "runs/x"}, "reads no alignment run"),
    ({"reward": "oracle-milestones", "text": "go left"}, "reads no instruction"),
    ({"reward": "random", "milestone_fpr": 0.05}, "for the milestone form only"),
    ({"reward": "random", "shaping": "milestone", "milestone_fpr": 0.05, "milestone_threshold": 0.9}, "not both"),
    ({"reward": "random", "shaping": "milestone", "milestone_fpr": 1.0}, r"milestone_fpr"),
    ({"reward": "none", "shaping_obs": True}, "shaping_obs is for a reward that shapes: reward none adds no"),
    ({"reward": "none", "shaping": "arrive"}, "reward none adds no shaping term"),
    ({"reward": "oracle-progress", "shaping": "kept", "death_cost": 0.1}, "death_cost set for the arrive form only"),
    ({"reward": "oracle-progress", "shaping": "arrive", "death_cost": 2.0}, r"death_cost"),
    ({"reward": "oracle-progress", "shaping": "arrive", "death_cost": -0.1}, r"death_cost"),
])
def test_bad_form_settings_are_one_line(bad, match):
    from extlearn.rl.args import TrainArgs, check_text

    with pytest.raises(ExtlearnError, match=match):
        a = TrainArgs(task=4, out="", **bad).check()
        check_text(a.text, a.reward)


def test_cli_refuses_a_bad_form_and_writes_nothing(learn_dir, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "never"
    for extra in (["--reward", "none", "--shaping", "milestone"], ["--reward", "random", "--milestone-threshold", "2"],
                  ["--reward", "none", "--shaping", "arrive"],
                  ["--reward", "oracle-progress", "--shaping", "arrive", "--death-cost", "3"],
                  ["--reward", "oracle-progress", "--shaping", "kept", "--death-cost", "0.1"],
                  ["--reward", "oracle-progress", "--align-model", str(tmp_path)]):
        p = subprocess.run([sys.executable, "-m", "extlearn", "rl", "train", "--task", "4", "--out", str(out),
                            "--learn-dir", str(learn_dir), *extra], capture_output=True, text=True)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert not out.exists()


def test_episode_records_count_lethal_touches(learn_dir, tmp_path):
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.train import train

    out = tmp_path / "run"
    train(TrainArgs(task=4, out=str(out), reward="oracle-milestones", shaping="ratchet", steps=256, eval_steps=0,
                    preset="fast", learn_dir=str(learn_dir)), progress=False)
    recs = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert recs and all(isinstance(r["lethal_touches"], int) and r["lethal_touches"] >= 0 for r in recs)
    assert all(r["language_return"] >= 0 for r in recs)  # the ratchet never charges


def test_a_play_calibrated_milestone_threshold(learn_dir, tmp_path):
    """milestone_fpr sets the threshold on random play from the task's start: a quantile of the
    run's own potential there, the same on every call, higher for a smaller false-positive rate;
    the run records it, and it is part of the run's identity."""
    from extlearn.game.tasks import learn_files
    from extlearn.rl.args import TrainArgs
    from extlearn.rl.presets import get_ppo_preset
    from extlearn.rl.train import train
    from extlearn.shaping.diagnose import play_threshold

    ckpt_dir, _ = learn_files(learn_dir)
    preset = get_ppo_preset("fast").env_preset

    def threshold(kind, fpr):
        pot = load_potential(kind, None, "", task=4, ckpt_dir=ckpt_dir, seed=0)
        return play_threshold(make_env(4, ckpt_dir, preset), pot, fpr, steps=300, seed=0)

    loose, strict = threshold("random", 0.5), threshold("random", 0.02)
    assert 0.4 < loose < 0.6 and 0.9 < strict <= 1.0 and threshold("random", 0.02) == strict
    assert threshold("oracle-progress", 0.05) < 0.5  # random play stays near the start of the path
    args = dict(task=4, reward="random", shaping="milestone", milestone_hold=2, lam=0.5, steps=64, eval_steps=0,
                preset="fast", learn_dir=str(learn_dir))
    a = TrainArgs(out=str(tmp_path / "run"), milestone_fpr=0.05, **args)
    assert a.identity()["milestone_fpr"] == 0.05 and "milestone_fpr" not in TrainArgs(out="", **args).identity()
    result = train(a, progress=False)
    assert 0.8 < result["milestone_threshold_from_play"] <= 1.0


def test_diagnose_tells_a_phi_that_reads_the_game_from_one_that_does_not(learn_dir):
    """`shaping diagnose`'s measures: the RAM oracle follows progress (Spearman, AUROC near the
    goal against far from it, both high); the random control, which ignores the frames, does not.
    A diagnosis that scored both alike would fail here."""
    from extlearn.shaping.diagnose import Settings, on_play

    settings = Settings(epsilons=(0.0, 1.0), rollouts=1, max_steps=150)
    oracle = on_play("oracle-progress", None, learn_dir, [4], settings)[0]
    rand = on_play("random", None, learn_dir, [4], settings)[0]
    assert oracle["auroc_near_far"] > 0.95 and oracle["spearman"] > 0.5  # progress along the path, not straight
    assert abs(rand["spearman"]) < 0.2 and abs(rand["auroc_near_far"] - 0.5) < 0.2
    # along the stored solution (epsilon 0) the oracle rises; the random control does not
    assert oracle["spearman_solution"] > 0.8 and abs(rand["spearman_solution"]) < 0.3
    assert set(oracle["per_epsilon"]) == {"0", "1"} and oracle["per_epsilon"]["0"]["steps"] < oracle["steps"]
    assert 0.3 < rand["mean_phi"] < 0.7 and 0.3 < rand["fires"] < 0.7
    # a milestone threshold set on far steps at 5% false positives: the oracle's near steps clear it, random's not
    assert oracle["near_hits"] == 1.0 and rand["near_hits"] < 0.25 and 0.85 < rand["far_threshold"] < 1.0


def test_diagnose_cli_reads_the_models_kind_and_refuses_bad_input(tiny_runs, learn_dir, tmp_path):
    import subprocess
    import sys

    base = [sys.executable, "-m", "extlearn", "shaping", "diagnose", "--learn-dir", str(learn_dir)]
    p = subprocess.run(base + ["--task", "8", "--align-model", str(tiny_runs["ext-learn"]), "--epsilon", "0",
                               "--max-steps", "30", "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["reward"] == "ext-learn" and out["tasks"] == [8] and out["per_task"][0]["steps"] > 0
    for bad, match in ((["--task", "4", "4", "--reward", "random"], "task 4 given twice"),
                       (["--task", "4", "--reward", "learn"], "needs --align-model"),
                       (["--task", "4"], "--align-model or --reward"),
                       (["--task", "4", "--reward", "random", "--epsilon", "2"], "expected distinct probabilities"),
                       (["--task", "4", "--reward", "random", "--text", "go"], "reads no instruction"),
                       (["--task", "4", "--align-model", str(tiny_runs["learn"]), "--reward", "ext-learn"],
                        "is a learn run")):
        p = subprocess.run(base + bad, capture_output=True, text=True)
        assert p.returncode == 2 and match in p.stderr and len(p.stderr.strip().splitlines()) == 1, (bad, p.stderr)


@pytest.mark.unit
def test_false_positive_threshold_is_the_conformal_quantile():
    from extlearn.align.metrics import false_positive_threshold

    neg = np.arange(1, 100) / 100.0  # 99 negatives: 0.01 .. 0.99
    assert false_positive_threshold(neg, 0.05) == pytest.approx(0.95)  # the ceil(100 * 0.95) = 95th smallest
    assert false_positive_threshold(neg[:10], 0.05) == 1.0  # 10 negatives cannot bound a 5% rate
    rng = np.random.default_rng(0)
    thr = false_positive_threshold(rng.random(2000), 0.05)
    assert np.mean(rng.random(100_000) > thr) == pytest.approx(0.05, abs=0.01)


def test_the_oracle_through_the_gymnasium_vector_wrapper_matches_one_env(ckpt_dir):
    """The vector wrapper hands the oracle each sub-env's place, reset steps included, and
    each env's phi is the single-env one."""
    import gymnasium as gym

    from extlearn.shaping import LanguageShapingVector

    det = replay_preset()
    rng = np.random.default_rng(5)
    acts = rng.integers(0, 18, size=(2, 120))  # long enough that an episode ends and the env resets

    want = [phi_along(load_potential("oracle-progress", None, "", task=4, ckpt_dir=ckpt_dir), ckpt_dir, a, det)
            for a in acts]
    pot = load_potential("oracle-progress", None, "", n_envs=2, task=4, ckpt_dir=ckpt_dir)
    genv = LanguageShapingVector(gym.vector.SyncVectorEnv([lambda: make_env(4, ckpt_dir, det)] * 2), pot)
    genv.reset(seed=0)
    got = [genv.step(acts[:, k])[-1]["phi"] for k in range(acts.shape[1])]
    for i in range(2):
        np.testing.assert_allclose(np.array(got)[: len(want[i]), i], want[i], atol=1e-6)


def test_the_shaping_state_beside_the_observation(ckpt_dir):
    """AddShapingObservation / VecAddShapingObservation: the form's state (kept: phi of the step
    before; ratchet: the episode's high) beside the screen, 0 where an episode begins; SB3's
    terminal_observation of an ended episode shows that episode's state."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from extlearn.shaping import AddShapingObservation, VecAddShapingObservation, VecLanguageShaping

    det = replay_preset()
    rec = load_solution(4)  # along the stored solution phi climbs to 1: every state is seen to change
    for form in ("kept", "ratchet", "milestone"):
        config = ShapingConfig(shaping=form, **({"milestone_hold": 3} if form == "milestone" else {}))
        solution_env = make_env(4, ckpt_dir, replay_preset(rec["frameskip"], rec["noops"]))
        pot = load_potential("oracle-progress", None, "", task=4, ckpt_dir=ckpt_dir)
        env = AddShapingObservation(LanguageShaping(solution_env, pot, config))
        obs, _ = env.reset(seed=0)
        assert env.observation_space["shaping"].contains(obs["shaping"]) and obs["shaping"][0] == 0.0
        high, held, paid, seen = 0.0, 0, False, set()
        for a in rec["actions"]:
            obs, _, term, trunc, info = env.step(a)
            high, held = max(high, info["phi"]), held + 1 if info["phi"] >= 0.5 else 0
            paid |= info["lang_reward"] > 0 if form == "milestone" else False
            want = {"kept": info["phi"], "ratchet": high, "milestone": 1.0 if paid else held / 3}[form]
            assert obs["shaping"][0] == pytest.approx(want, abs=1e-6)
            assert obs["image"].shape == solution_env.observation_space.shape
            seen.add(round(float(obs["shaping"][0]), 3))
            if term or trunc:
                break
        assert info["success"] and obs["shaping"][0] == pytest.approx(1.0)  # the goal's state, not the next reset's
        assert len(seen) >= (4 if form == "milestone" else 10)

    pot = load_potential("oracle-progress", None, "", n_envs=2, task=4, ckpt_dir=ckpt_dir)
    venv = VecAddShapingObservation(VecLanguageShaping(DummyVecEnv([lambda: make_env(4, ckpt_dir, det)] * 2), pot,
                                                       ShapingConfig(shaping="kept")))
    obs = venv.reset()
    assert obs["shaping"].shape == (2, 1) and not obs["shaping"].any()
    acts = np.random.default_rng(5).integers(0, 18, size=(2, 150))
    ended = []
    for k in range(acts.shape[1]):
        venv.step_async(acts[:, k])
        obs, _, dones, infos = venv.step_wait()
        for i, info in enumerate(infos):
            if dones[i]:
                ended.append(info["phi"])
                assert obs["shaping"][i, 0] == 0.0  # the new episode's
                assert info["terminal_observation"]["shaping"][0] == pytest.approx(info["phi"], abs=1e-6)
            else:
                assert obs["shaping"][i, 0] == pytest.approx(info["phi"], abs=1e-6)
    assert any(ended), "an episode ends with phi above 0 (the ended state is told from the new one's)"
    with pytest.raises(ValueError, match="wraps a VecLanguageShaping"):
        VecAddShapingObservation(DummyVecEnv([lambda: make_env(4, ckpt_dir, det)]))

    import gymnasium as gym

    from extlearn.shaping import AddShapingObservationVector, LanguageShapingVector

    pot = load_potential("oracle-progress", None, "", n_envs=2, task=4, ckpt_dir=ckpt_dir)
    genv = AddShapingObservationVector(LanguageShapingVector(
        gym.vector.SyncVectorEnv([lambda: make_env(4, ckpt_dir, det)] * 2), pot, ShapingConfig(shaping="kept")))
    obs, _ = genv.reset(seed=0)
    assert genv.observation_space.contains(obs) and not obs["shaping"].any()
    resetting, ended = np.zeros(2, dtype=bool), 0
    for k in range(acts.shape[1]):
        obs, _, term, trunc, infos = genv.step(acts[:, k])
        want = np.where(resetting, 0.0, infos["phi"])  # next-step autoreset: the step after an end is a reset
        np.testing.assert_allclose(obs["shaping"][:, 0], want, atol=1e-6)
        resetting = np.logical_or(term, trunc)
        ended += resetting.sum()
    assert ended >= 1


def test_a_run_whose_policy_sees_the_shaping_state(learn_dir, tmp_path):
    """shaping_obs: the policy (and its critic) read the state beside the Nature CNN's 512
    features; the run's identity says so, a run without it keeps its old id."""
    from safetensors.torch import load_file

    from extlearn.rl.args import TrainArgs
    from extlearn.rl.train import train

    base = dict(task=4, reward="oracle-progress", shaping="kept", steps=256, eval_steps=200, preset="fast",
                checkpoint_every=128, learn_dir=str(learn_dir))
    r = train(TrainArgs(out=str(tmp_path / "seen"), shaping_obs=True, **base), progress=False)
    assert r["identity"]["shaping_obs"] is True and r["eval"]["steps"] == 200 and r["eval"]["episodes"] >= 1
    weights = load_file(str(tmp_path / "seen" / "checkpoint" / "policy.safetensors"))
    assert weights["action_net.weight"].shape[1] == weights["value_net.weight"].shape[1] == 513
    assert "shaping_obs" not in TrainArgs(out="", **base).identity()


@pytest.mark.unit
def test_every_form_of_the_registry_has_its_row_in_the_docs():
    """docs/shaping.md's table of what each form pays is the registry's: one row per form, and
    every form says what it pays at each kind of episode end."""
    from pathlib import Path

    from extlearn.shaping.forms import EPISODE_ENDS, FORMS

    doc = (Path(__file__).resolve().parent.parent / "docs" / "shaping.md").read_text()
    rows = {line.split("|")[1].strip().strip("`") for line in doc.splitlines() if line.startswith("| `")}
    assert set(FORMS) <= rows, f"forms without a row in docs/shaping.md: {set(FORMS) - rows}"
    assert all(set(form.pays) == set(EPISODE_ENDS) for form in FORMS.values())
