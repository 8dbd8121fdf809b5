"""Goal predicates, episode rules, stored solutions and the human instructions."""

import numpy as np
import pytest
from conftest import step

from extlearn.common.errors import ExtlearnError
from extlearn.game import ram as R
from extlearn.game.env import get_preset, make_env
from extlearn.game.solutions import load_solution, replay_solution
from extlearn.game.tasks import TASKS, get_task, load_instructions


def ram_at(room, x, y, item=1, inventory=0):
    ram = np.zeros(128, dtype=np.uint8)
    ram[R.ROOM], ram[R.PLAYER_X], ram[R.PLAYER_Y], ram[R.ROOM_ITEM], ram[R.INVENTORY] = room, x, y, item, inventory
    return ram


@pytest.mark.unit
def test_goal_predicate_tolerance_and_room():
    t = TASKS[2]  # room 0 (77, 138)
    assert t.reached(ram_at(0, 77, 138))
    assert t.reached(ram_at(0, 82, 133)) and t.reached(ram_at(0, 72, 143))
    assert not t.reached(ram_at(0, 83, 138)) and not t.reached(ram_at(0, 77, 144))
    assert not t.reached(ram_at(1, 77, 138))


@pytest.mark.unit
def test_item_and_key_requirements():
    t1, t13 = TASKS[1], TASKS[13]
    assert not t1.reached(ram_at(0, 27, 235, item=1))  # item still in the room
    assert t1.reached(ram_at(0, 27, 235, item=0))
    assert not t13.reached(ram_at(8, 77, 235, inventory=0))
    assert t13.reached(ram_at(8, 77, 235, inventory=0x02))
    assert not t13.reached(ram_at(8, 77, 235, inventory=0x80))  # a torch is not the key


@pytest.mark.unit
def test_unknown_task():
    with pytest.raises(ExtlearnError, match="unknown task '16'"):
        get_task("16")
    with pytest.raises(ExtlearnError, match="unknown task 'x'"):
        get_task("x")


@pytest.mark.parametrize("task_id", list(TASKS))
def test_stored_solution_reaches_goal(ckpt_dir, task_id):
    rec = load_solution(task_id)
    rep = replay_solution(TASKS[task_id], rec, ckpt_dir)
    assert rep.success and rep.steps <= 1000
    assert TASKS[task_id].reached(rep.rams[-1])
    assert not TASKS[task_id].reached(rep.rams[0])


def test_random_policy_mostly_fails(ckpt_dir):
    """Two LEARN-preset episodes per task of uniformly random actions: the tasks are not trivial."""
    successes, episodes = 0, 0
    rng = np.random.default_rng(0)
    for task_id in TASKS:
        env = make_env(task_id, ckpt_dir, preset="learn", max_steps=400)
        for ep in range(2):
            env.reset(seed=100 * task_id + ep)
            while True:
                _, reward, terminated, truncated, info = env.step(int(rng.integers(18)))
                if terminated or truncated:
                    break
            successes += int(info["success"])
            episodes += 1
    assert successes / episodes < 0.2, f"{successes}/{episodes} random episodes solved a task"


def test_lost_life_ends_episode_without_reward(ckpt_dir):
    env = make_env(11, ckpt_dir, deterministic=True)
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(4)  # LEFT: walks off the platform
        if terminated or truncated:
            break
    assert terminated and not truncated and info["lost_life"] and reward == 0.0 and not info["success"]


# Task 14 (deterministic preset, 9 set-up NOOPs): climb, then leap for the key from the rope
# top; the player falls through the goal box (77, 155) and dies on the floor below.
LETHAL_14 = [0] * 15 + [2] * 5 + [10] * 3 + [7] * 3 + [6] * 5 + [15] * 6


def test_lethal_touch_of_the_goal_is_no_success(ckpt_dir, task_ale):
    """LEARN's predicate holds on the touch frame (so the old rule paid +1 and ended the
    episode); the survival rule pays nothing, and the episode ends when the life is lost."""
    env = make_env(14, ckpt_dir, deterministic=True)
    env.reset(seed=0)
    ale = env.unwrapped.ale
    for a in LETHAL_14:
        obs, reward, terminated, truncated, info = env.step(a)
        assert not terminated and not truncated
    assert TASKS[14].reached(ale.getRAM()) and info["lethal_touch"]
    assert reward == 0.0 and not info["success"]
    raw = task_ale(14)  # the same frames on a bare emulator: the check left this one as it was
    for a in LETHAL_14:
        step(raw, a)
    np.testing.assert_array_equal(raw.getRAM(), ale.getRAM())
    np.testing.assert_array_equal(raw.getScreenRGB(), ale.getScreenRGB())
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(0)
        if terminated or truncated:
            break
    assert terminated and info["lost_life"] and not info["success"] and reward == 0.0


def test_step_cap_counts_setup_noops(ckpt_dir):
    env = make_env(4, ckpt_dir, deterministic=True, max_steps=50)
    _, info = env.reset(seed=0)
    assert info["task_steps"] == 9
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(0)
        n += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and n == 41 and info["task_steps"] == 50


def test_learn_preset_random_noops_and_frameskip(ckpt_dir):
    env = make_env(4, ckpt_dir, preset="learn")
    noops = {env.reset(seed=s)[1]["task_steps"] for s in range(12)}
    assert min(noops) >= 9 and max(noops) <= 38 and len(noops) > 3
    skips = {env.step(0)[4]["frames"] for _ in range(30)}
    assert skips == {2, 3, 4}


def test_presets_shapes(ckpt_dir):
    assert make_env(4, ckpt_dir, preset="learn").reset(seed=0)[0].shape == (1, 84, 84)
    env = make_env(4, ckpt_dir, preset="default")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert env.unwrapped.get_action_meanings()[:5] == ["NOOP", "FIRE", "UP", "RIGHT", "LEFT"]
    assert [a.value for a in env.unwrapped._action_set] == list(range(18))  # agent action == ALE action
    p = get_preset("default", deterministic=True)
    assert p.sticky == 0 and p.frameskip == 4 and p.random_noops == 0


def test_plain_game_without_task():
    obs, _ = make_env().reset(seed=0)
    assert obs.shape == (1, 84, 84)


def test_instructions(learn_dir):
    instr = load_instructions(learn_dir / "test_lang_data.pkl")
    assert sorted(instr) == list(TASKS) and all(len(v) == 3 for v in instr.values())
    assert instr[4][0] == "climb down the ladder"
    assert instr[13][2] == "go up the ladder and jump to get the key"


def test_an_action_outside_the_set_is_refused_not_a_native_abort(ckpt_dir):
    env = make_env(4, ckpt_dir, "default")
    env.reset(seed=0)
    for bad in (200, -1, 2**70, 3.0, True):
        with pytest.raises(ExtlearnError, match="expected an integer in 0..17"):
            env.step(bad)
    env.step(np.int64(3))
    env.step(np.array(3))
