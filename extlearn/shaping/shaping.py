"""Potential-based language shaping, r' = r_env + lambda * (gamma * phi_t - phi_{t-1}).

phi is 0 at an episode's start and, with ``zero_at_termination`` (default), at a terminal
step (not at a time-limit truncation), so the shaping terms of an episode telescope and the
optimal policy is unchanged (Ng et al., 1999). Three wrappers share one core:

* :class:`LanguageShaping` — one Gymnasium env;
* :class:`LanguageShapingVector` — a Gymnasium vector env (next-step autoreset);
* :class:`VecLanguageShaping` — a Stable-Baselines3 ``VecEnv``.

The vector versions batch the model over envs. Every step's ``info`` carries ``env_reward``,
``lang_reward`` and ``phi``; an episode's last step carries ``episode_returns`` =
``{"env", "language", "length", "success"}``. Screens for Ext-LEARN come from
:class:`~extlearn.shaping.capture.CaptureClipScreens`, which each (sub-)env must include
(the single-env wrapper adds it itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from extlearn.errors import ExtlearnError
from extlearn.shaping.capture import CaptureClipScreens, find_wrapper


@dataclass(frozen=True)
class ShapingConfig:
    lam: float = 1.0  # weight of the language term (LEARN's lang_coeff)
    gamma: float = 0.99  # should equal the agent's discount
    zero_at_termination: bool = True
    # The language term fades out over the first `fade` successful episodes: an episode begun
    # after n successes is shaped with lam * max(0, 1 - n / fade). Shaping's job is to find the
    # goal; once the task's own reward comes, the model's noise only competes with it. lam is
    # constant within an episode, so each episode's terms still telescope. 0: never fades.
    fade: int = 0

    def __post_init__(self):
        for name in ("lam", "gamma"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ExtlearnError(f"shaping {name} must be a finite number, not {v!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ExtlearnError(f"shaping gamma must be in [0, 1], not {self.gamma}")
        if isinstance(self.fade, bool) or not isinstance(self.fade, int) or self.fade < 0:
            raise ExtlearnError(f"shaping fade must be a whole number of successful episodes >= 0, not {self.fade!r}")


class _Shaper:
    """Per-env shaping state for n envs; the wrappers only translate their APIs into this."""

    def __init__(self, potential, config: ShapingConfig):
        self.potential, self.cfg = potential, config
        n = potential.n_envs
        self.prev = np.zeros(n, dtype=np.float64)
        self.env_ret = np.zeros(n)
        self.lang_ret = np.zeros(n)
        self.length = np.zeros(n, dtype=np.int64)
        self.lam = np.full(n, float(config.lam))  # each env's episode's weight
        self.successes = 0  # successful episodes so far (a resumed run sets it from its records)

    def episode_lam(self) -> float:
        if not self.cfg.fade:
            return float(self.cfg.lam)
        return float(self.cfg.lam) * max(0.0, 1.0 - self.successes / self.cfg.fade)

    def reset(self, i: int) -> None:
        self.potential.reset(i)
        self.prev[i] = self.env_ret[i] = self.lang_ret[i] = 0.0
        self.length[i] = 0
        self.lam[i] = self.episode_lam()

    def step(self, rewards, terminated, truncated, actions, infos: list[dict]) -> np.ndarray:
        """Shaped rewards; writes env_reward, lang_reward, phi (and episode_returns) into infos."""
        phi = self.potential.step(actions, infos).astype(np.float64)
        if self.cfg.zero_at_termination:
            phi = np.where(terminated, 0.0, phi)
        lang = self.lam * (self.cfg.gamma * phi - self.prev)
        rewards = np.asarray(rewards, dtype=np.float64)
        self.env_ret += rewards
        self.lang_ret += lang
        self.length += 1
        self.prev = phi
        for i, info in enumerate(infos):
            info.update(env_reward=float(rewards[i]), lang_reward=float(lang[i]), phi=float(phi[i]))
            if terminated[i] or truncated[i]:
                info["episode_returns"] = {"env": float(self.env_ret[i]), "language": float(self.lang_ret[i]),
                                           "length": int(self.length[i]), "success": bool(info.get("success", False))}
                self.successes += info["episode_returns"]["success"]
                self.reset(i)
        return rewards + lang


class LanguageShaping(gym.Wrapper):
    """One env; ``potential`` built for ``n_envs=1`` (see :func:`~extlearn.shaping.load_potential`)."""

    def __init__(self, env: gym.Env, potential, config: ShapingConfig = ShapingConfig()):
        if potential.n_envs != 1:
            raise ValueError("LanguageShaping wraps one env: build the potential with n_envs=1")
        if potential.needs_screens and find_wrapper(env, CaptureClipScreens, required=False) is None:
            env = CaptureClipScreens(env)
        super().__init__(env)
        self.shaper = _Shaper(potential, config)

    def reset(self, **kwargs):
        self.shaper.reset(0)
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        shaped = self.shaper.step([reward], [terminated], [truncated], [action], [info])
        return obs, float(shaped[0]), terminated, truncated, info


class LanguageShapingVector(gym.vector.VectorWrapper):
    """A Gymnasium vector env whose sub-envs include :class:`CaptureClipScreens` (for
    Ext-LEARN). Assumes the default next-step autoreset: the step after an episode ends is the
    reset step, with reward 0 and no shaping."""

    def __init__(self, env: gym.vector.VectorEnv, potential, config: ShapingConfig = ShapingConfig()):
        super().__init__(env)
        if potential.n_envs != env.num_envs:
            raise ValueError(f"potential built for {potential.n_envs} envs, the vector env has {env.num_envs}")
        mode = env.metadata.get("autoreset_mode")
        if mode is not None and getattr(mode, "value", mode) != "NextStep":
            raise ValueError(f"LanguageShapingVector supports next-step autoreset, not {mode}")
        self.shaper = _Shaper(potential, config)
        self._resetting = np.zeros(env.num_envs, dtype=bool)

    def reset(self, **kwargs):
        for i in range(self.num_envs):
            self.shaper.reset(i)
        self._resetting[:] = False
        return self.env.reset(**kwargs)

    def step(self, actions):
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        per_env = [{k: infos[k][i] for k in ("clip_screens", "frames", "success") if k in infos and infos[f"_{k}"][i]}
                   for i in range(self.num_envs)]
        for i in np.flatnonzero(self._resetting):  # this step was a reset: nothing played, nothing shaped
            self.shaper.reset(i)
            per_env[i] = {"clip_screens": []}
        shaped = self.shaper.step(rewards, terminated, truncated, actions, per_env)
        for i in np.flatnonzero(self._resetting):
            shaped[i], per_env[i]["lang_reward"] = rewards[i], 0.0
            self.shaper.reset(i)
        self._resetting = np.logical_or(terminated, truncated)
        for key in ("env_reward", "lang_reward", "phi"):
            infos[key] = np.array([d.get(key, 0.0) for d in per_env])
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        ep = [d.get("episode_returns") for d in per_env]
        if any(e is not None for e in ep):
            infos["episode_returns"] = np.array(ep, dtype=object)
            infos["_episode_returns"] = np.array([e is not None for e in ep])
        return obs, shaped.astype(np.float64), terminated, truncated, infos


try:
    from stable_baselines3.common.vec_env import VecEnvWrapper
except ImportError:  # SB3 is a dependency; this keeps the Gymnasium wrappers importable without it
    VecEnvWrapper = object


class VecLanguageShaping(VecEnvWrapper):
    """A Stable-Baselines3 VecEnv (DummyVecEnv or SubprocVecEnv) whose envs include
    :class:`CaptureClipScreens` (for Ext-LEARN). SB3 resets an env inside the step that ends
    its episode; the screens of the new episode's set-up arrive with its first step."""

    def __init__(self, venv, potential, config: ShapingConfig = ShapingConfig()):
        super().__init__(venv)
        if potential.n_envs != venv.num_envs:
            raise ValueError(f"potential built for {potential.n_envs} envs, the VecEnv has {venv.num_envs}")
        self.shaper = _Shaper(potential, config)
        self._actions = None

    def reset(self):
        for i in range(self.num_envs):
            self.shaper.reset(i)
        return self.venv.reset()

    def step_async(self, actions):
        self._actions = np.asarray(actions).reshape(self.num_envs)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        truncated = np.array([bool(d.get("TimeLimit.truncated", False)) for d in infos])
        terminated = np.logical_and(dones, ~truncated)
        shaped = self.shaper.step(rewards, terminated, truncated, self._actions, list(infos))
        return obs, shaped.astype(np.float32), dones, infos
