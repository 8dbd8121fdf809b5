"""Language shaping: the language reward from phi under a shaping form, for Gymnasium and SB3.

The forms (``ShapingConfig.shaping``; extlearn.kinds.SHAPINGS):

* ``potential`` (default) — r' = r_env + lambda * (gamma * phi_t - phi_{t-1}); phi is 0 at an
  episode's start and at a terminal step (not at a time-limit truncation), so the shaping terms
  of an episode telescope and the optimal policy is unchanged (Ng et al., 1999);
* ``kept`` — the same with phi not zeroed at termination (LEARN's choice): a success keeps the
  potential it reached, so the episode's terms sum to about +lambda * phi_T. Not policy-invariant;
  a lost life keeps it too, so an agent can bank phi and die;
* ``arrive`` — the same, with phi kept when the episode ends at the goal (a success) or at the
  time limit, and zeroed when it ends in a lost life (set to ``-death_cost``, 0 by default): a
  success's terms sum to about +lambda * phi_T, a death's to about -lambda * death_cost. Not
  policy-invariant: it still pays for getting near the goal and staying alive until the time limit;
* ``ratchet`` — lambda * (the episode's new high of phi - its previous high): never negative,
  never paid back, so a success pays its full +1. Not potential-based: it pays for reaching
  states, not for the difference between them, and can make a detour that reaches a high phi
  and turns back worth more than the goal;
* ``milestone`` — a one-off bonus lambda, once per episode, the step phi has been at or above
  ``milestone_threshold`` for ``milestone_hold`` consecutive steps. Not potential-based.

Three wrappers share one core:

* :class:`LanguageShaping` — one Gymnasium env;
* :class:`LanguageShapingVector` — a Gymnasium vector env (next-step autoreset);
* :class:`VecLanguageShaping` — a Stable-Baselines3 ``VecEnv``.

Each form's language reward depends on the episode so far through the form's own state (phi of
the step before under potential and kept, the episode's high under ratchet, the steps held and
the bonus paid under milestone), which the screen does not show. :class:`AddShapingObservation`
(one env), :class:`AddShapingObservationVector` (Gymnasium vector) and
:class:`VecAddShapingObservation` (SB3) put that state beside the observation, ``{"image": obs,
"shaping": [state]}``, so the policy and its critic see it. phi itself may still rest on more
than the agent sees (Ext-LEARN's window of frames and its smoothing are longer than the frame
stack; LEARN's counts the episode's actions): only for the RAM oracle does this make the shaped
reward Markov.

The vector versions batch the model over envs. Every step's ``info`` carries ``env_reward``,
``lang_reward``, ``phi`` and ``shaping_state`` (the form's state, below); an episode's last step
carries ``episode_returns`` = ``{"env", "language", "length", "success", "lethal_touches"}``.
Screens for Ext-LEARN come from :class:`~extlearn.shaping.capture.CaptureClipScreens`, which
each (sub-)env must include (the single-env wrapper adds it itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.kinds import DEFAULT_SHAPING, SHAPINGS
from extlearn.shaping.capture import CaptureClipScreens, find_wrapper

MAX_HOLD = 1000  # milestone_hold: steps (an episode's length at most)


@dataclass(frozen=True)
class ShapingConfig:
    lam: float = 1.0  # weight of the language term (LEARN's lang_coeff); the milestone form's bonus
    gamma: float = 0.99  # should equal the agent's discount
    shaping: str = DEFAULT_SHAPING  # the shaping form: potential, kept, arrive, ratchet or milestone
    # The language term fades out over the first `fade` successful episodes: an episode begun
    # after n successes is shaped with lam * max(0, 1 - n / fade). Shaping's job is to find the
    # goal; once the task's own reward comes, the model's noise only competes with it. lam is
    # constant within an episode, so each episode's terms still telescope. 0: never fades.
    fade: int = 0
    milestone_threshold: float = 0.5  # the milestone form: phi at or above this ...
    milestone_hold: int = 1  # ... for this many consecutive steps pays the bonus
    # The arrive form: phi at a lost life's terminal step is -death_cost (in phi's units, so the
    # death costs lambda * death_cost beyond paying back what was banked). 0: phi is zeroed.
    death_cost: float = 0.0

    def __post_init__(self):
        for name in ("lam", "gamma", "milestone_threshold", "death_cost"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ExtlearnError(f"shaping {name} must be a finite number, not {v!r}")
        if self.lam < 0:
            raise ExtlearnError(f"shaping lam must be >= 0, not {self.lam}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ExtlearnError(f"shaping gamma must be in [0, 1], not {self.gamma}")
        if self.shaping not in SHAPINGS:
            raise ExtlearnError(f"shaping form {self.shaping!r}: expected one of {', '.join(SHAPINGS)}")
        if isinstance(self.fade, bool) or not isinstance(self.fade, int) or self.fade < 0:
            raise ExtlearnError(f"shaping fade must be a whole number of successful episodes >= 0, not {self.fade!r}")
        if not 0.0 < self.milestone_threshold <= 1.0:
            raise ExtlearnError(f"shaping milestone_threshold must be in (0, 1], not {self.milestone_threshold}")
        if not 0.0 <= self.death_cost <= 1.0:
            raise ExtlearnError(f"shaping death_cost must be in [0, 1] (phi's units), not {self.death_cost}")
        if self.death_cost and self.shaping != "arrive":
            raise ExtlearnError(f"shaping death_cost is for the arrive form, not {self.shaping}")
        h = self.milestone_hold
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_HOLD:
            raise ExtlearnError(f"shaping milestone_hold must be a whole number of steps in 1..{MAX_HOLD}, not {h!r}")


class _Shaper:
    """Per-env shaping state for n envs; the wrappers only translate their APIs into this."""

    def __init__(self, potential, config: ShapingConfig):
        self.potential, self.cfg = potential, config
        n = potential.n_envs
        self.prev = np.zeros(n, dtype=np.float64)  # phi of the step before (potential, kept, arrive)
        self.high = np.zeros(n, dtype=np.float64)  # the episode's highest phi so far (ratchet)
        self.held = np.zeros(n, dtype=np.int64)  # consecutive steps at or above the threshold (milestone)
        self.paid = np.zeros(n, dtype=bool)  # the episode's milestone bonus paid (milestone)
        self.env_ret = np.zeros(n)
        self.lang_ret = np.zeros(n)
        self.length = np.zeros(n, dtype=np.int64)
        self.lethal = np.zeros(n, dtype=np.int64)  # goal touches by a player already falling to his death
        self.lam = np.full(n, float(config.lam))  # each env's episode's weight
        self.successes = 0  # successful episodes so far (a resumed run sets it from its records)

    def episode_lam(self) -> float:
        if not self.cfg.fade:
            return float(self.cfg.lam)
        return float(self.cfg.lam) * max(0.0, 1.0 - self.successes / self.cfg.fade)

    def reset(self, i: int) -> None:
        self.potential.reset(i)
        self.prev[i] = self.high[i] = self.env_ret[i] = self.lang_ret[i] = 0.0
        self.length[i] = self.lethal[i] = self.held[i] = 0
        self.paid[i] = False
        self.lam[i] = self.episode_lam()

    def _language(self, phi: np.ndarray) -> np.ndarray:
        form = self.cfg.shaping
        if form == "ratchet":
            gain = np.maximum(0.0, phi - self.high)
            self.high = np.maximum(self.high, phi)
            return self.lam * gain
        if form == "milestone":
            self.held = np.where(phi >= self.cfg.milestone_threshold, self.held + 1, 0)
            fire = (self.held >= self.cfg.milestone_hold) & ~self.paid
            self.paid |= fire
            return np.where(fire, self.lam, 0.0)
        lang = self.lam * (self.cfg.gamma * phi - self.prev)
        self.prev = phi
        return lang

    def state(self) -> np.ndarray:
        """What the form's next language reward depends on beside phi: phi of the step before
        (potential, kept, arrive), the episode's high (ratchet), the share of the hold done and 1 once the
        bonus is paid (milestone); 0 at an episode's start."""
        if self.cfg.shaping == "ratchet":
            return self.high.copy()
        if self.cfg.shaping == "milestone":
            return np.where(self.paid, 1.0, self.held / self.cfg.milestone_hold)
        return self.prev.copy()

    def step(self, rewards, terminated, truncated, actions, infos: list[dict]) -> np.ndarray:
        """Shaped rewards; writes env_reward, lang_reward, phi, shaping_state (and episode_returns)
        into infos."""
        phi = self.potential.step(actions, infos).astype(np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        if self.cfg.shaping == "potential":
            phi = np.where(terminated, 0.0, phi)
        elif self.cfg.shaping == "arrive":  # a terminal step that is not a success is a lost life
            died = terminated & ~np.array([bool(info.get("success", False)) for info in infos])
            phi = np.where(died, -self.cfg.death_cost, phi)
        lang = self._language(phi)
        state = self.state()  # before an ended episode's reset below: the state its last observation shows
        rewards = np.asarray(rewards, dtype=np.float64)
        self.env_ret += rewards
        self.lang_ret += lang
        self.length += 1
        for i, info in enumerate(infos):
            self.lethal[i] += bool(info.get("lethal_touch", False))
            info.update(env_reward=float(rewards[i]), lang_reward=float(lang[i]), phi=float(phi[i]),
                        shaping_state=float(state[i]))
            if terminated[i] or truncated[i]:
                info["episode_returns"] = {"env": float(self.env_ret[i]), "language": float(self.lang_ret[i]),
                                           "length": int(self.length[i]), "success": bool(info.get("success", False)),
                                           "lethal_touches": int(self.lethal[i])}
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


# What the shaper and the potentials read of a sub-env's info (the RAM oracle reads the player's place).
_PASSED = ("clip_screens", "frames", "success", "lethal_touch", "room", "x", "y", "condition_met")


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
        per_env = [{k: infos[k][i] for k in _PASSED if k in infos and infos[f"_{k}"][i]}
                   for i in range(self.num_envs)]
        for i in np.flatnonzero(self._resetting):  # this step was a reset: nothing played, nothing shaped
            self.shaper.reset(i)
            per_env[i] = {**per_env[i], "clip_screens": [], "success": False, "lethal_touch": False}
        shaped = self.shaper.step(rewards, terminated, truncated, actions, per_env)
        for i in np.flatnonzero(self._resetting):
            shaped[i], per_env[i]["lang_reward"], per_env[i]["shaping_state"] = rewards[i], 0.0, 0.0
            self.shaper.reset(i)
        self._resetting = np.logical_or(terminated, truncated)
        for key in ("env_reward", "lang_reward", "phi", "shaping_state"):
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


# phi is a probability (prob form), 2p - 1 (learn form) or a share of the way (the RAM oracle)
SHAPING_STATE_SPACE = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def _with_state(obs, state: float) -> dict:
    return {"image": obs, "shaping": np.array([state], dtype=np.float32)}


class AddShapingObservation(gym.Wrapper):
    """Observations ``{"image": the env's, "shaping": [the shaping form's state]}`` (see the
    module's notes) of an env wrapped by :class:`LanguageShaping`."""

    def __init__(self, env: gym.Env):
        if find_wrapper(env, LanguageShaping, required=False) is None:
            raise ValueError("AddShapingObservation wraps an env wrapped by LanguageShaping")
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({"image": env.observation_space, "shaping": SHAPING_STATE_SPACE})

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return _with_state(obs, 0.0), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return _with_state(obs, info["shaping_state"]), reward, terminated, truncated, info


class AddShapingObservationVector(gym.vector.VectorWrapper):
    """:class:`AddShapingObservation` for a :class:`LanguageShapingVector` vector env: an ended
    episode's last observation shows its state, the reset step after it 0."""

    def __init__(self, env: gym.vector.VectorEnv):
        if not isinstance(env, LanguageShapingVector):
            raise ValueError("AddShapingObservationVector wraps a LanguageShapingVector vector env")
        super().__init__(env)
        self.single_observation_space = gym.spaces.Dict({"image": env.single_observation_space,
                                                         "shaping": SHAPING_STATE_SPACE})
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

    def reset(self, **kwargs):
        obs, infos = self.env.reset(**kwargs)
        return {"image": obs, "shaping": np.zeros((self.num_envs, 1), dtype=np.float32)}, infos

    def step(self, actions):
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        ended = np.logical_or(terminated, truncated)  # the shaper has reset these already
        state = np.where(ended, infos["shaping_state"], self.env.shaper.state())
        return {"image": obs, "shaping": state.astype(np.float32)[:, None]}, rewards, terminated, truncated, infos


class VecAddShapingObservation(VecEnvWrapper):
    """:class:`AddShapingObservation` for a :class:`VecLanguageShaping` VecEnv. An env whose
    episode ended shows its new episode's state (0); its ``terminal_observation``, which SB3
    bootstraps a truncated episode's value from, shows the ended one's."""

    def __init__(self, venv):
        if not isinstance(venv, VecLanguageShaping):
            raise ValueError("VecAddShapingObservation wraps a VecLanguageShaping VecEnv")
        super().__init__(venv, observation_space=gym.spaces.Dict(
            {"image": venv.observation_space, "shaping": SHAPING_STATE_SPACE}))

    def _add(self, obs) -> dict:
        return {"image": obs, "shaping": self.venv.shaper.state().astype(np.float32)[:, None]}

    def reset(self):
        return self._add(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = _with_state(info["terminal_observation"], info["shaping_state"])
        return self._add(obs), rewards, dones, infos
