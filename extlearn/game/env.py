"""Environment factory: Montezuma's Revenge (optionally as one of LEARN's tasks) under a preset."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import ale_py
import gymnasium as gym
from gymnasium.wrappers import FrameStackObservation, ReshapeObservation, ResizeObservation

from extlearn.common.errors import ExtlearnError
from extlearn.game.emulator import GYM_ID  # also silences ALE's banner
from extlearn.game.forks import get_fork
from extlearn.game.tasks import MAX_EPISODE_STEPS, get_task, start_ram
from extlearn.game.wrappers import FrameSkip, TaskEpisode

gym.register_envs(ale_py)


@dataclass(frozen=True)
class Preset:
    """How the agent sees and drives the game."""

    name: str
    frameskip: int | tuple[int, int]  # an int, or an inclusive range drawn per step
    sticky: float  # ALE's repeat_action_probability, applied per emulator frame
    size: int = 84  # observations are size x size grayscale
    stack: int = 1  # frames stacked along the first axis
    noops: int = 9  # set-up NOOP steps after a task's start state ...
    random_noops: int = 29  # ... plus a uniform 0..random_noops more

    def deterministic(self) -> Preset:
        """Same observations, no randomness: sticky 0, the largest frame skip, fixed NOOPs.

        Used by tests and by the task solver, whose action sequences replay exactly here.
        """
        skip = self.frameskip if isinstance(self.frameskip, int) else self.frameskip[1]
        return replace(self, name=f"{self.name}-deterministic", frameskip=skip, sticky=0.0, random_noops=0)


PRESETS: dict[str, Preset] = {
    # LEARN's setting (gym MontezumaRevenge-v0): frame skip {2,3,4}, sticky 0.25, one frame.
    "learn": Preset("learn", frameskip=(2, 4), sticky=0.25, stack=1),
    "default": Preset("default", frameskip=4, sticky=0.25, stack=4),
}


def get_preset(name: str, deterministic: bool = False) -> Preset:
    try:
        preset = PRESETS[name]
    except KeyError:
        raise ExtlearnError(f"unknown preset {name!r}: expected one of {', '.join(PRESETS)}") from None
    return preset.deterministic() if deterministic else preset


def replay_preset(frameskip: int | None = None, noops: int | None = None) -> Preset:
    """The preset stored solutions, traces and evaluation episodes play under: LEARN's env made
    deterministic (no sticky actions, a fixed frame skip and set-up), with a record's own frame
    skip and set-up NOOPs where it has them."""
    preset = get_preset("learn", deterministic=True)
    return replace(preset, frameskip=preset.frameskip if frameskip is None else frameskip,
                   noops=preset.noops if noops is None else noops)


def make_env(
    task: int | None = None,
    ckpt_dir: str | Path | None = None,
    preset: str | Preset = "learn",
    deterministic: bool = False,
    max_steps: int = MAX_EPISODE_STEPS,
    fork: str | None = None,
) -> gym.Env:
    """Montezuma's Revenge with observations of shape ``(stack, size, size)``, uint8.

    With ``task``, episodes are LEARN's task ``task`` started from ``ckpt_dir`` (see
    :class:`TaskEpisode`); without, the plain game from its first room. With ``fork`` too (an id
    of :data:`extlearn.game.forks.FORKS` that has ``task`` among its goals), they end with +1 at
    either of the fork's goals, and ``info["goal"]`` names the one reached.
    """
    p = get_preset(preset, deterministic) if isinstance(preset, str) else preset
    if fork is not None and task is None:
        raise ExtlearnError(f"{fork}: a fork needs the task it is told (one of its goals)", setting="fork")
    # a fork's other goal; a task that is not one of its goals is refused
    others = () if fork is None else (get_task(get_fork(fork).other(get_task(task).id)),)
    env = gym.make(
        GYM_ID,
        frameskip=1,
        repeat_action_probability=p.sticky,
        obs_type="grayscale",
        full_action_space=False,
        disable_env_checker=True,
    )
    env = FrameSkip(env, p.frameskip)
    if task is not None:
        if ckpt_dir is None:
            raise ExtlearnError("is needed for a task (LEARN's game_state_ckpts directory)", setting="ckpt_dir")
        t = get_task(task)
        env = TaskEpisode(env, t, start_ram(t, ckpt_dir), p.noops, p.random_noops, max_steps, others)
    env = ResizeObservation(env, (p.size, p.size))
    env = FrameStackObservation(env, p.stack) if p.stack > 1 else ReshapeObservation(env, (1, p.size, p.size))
    return env
