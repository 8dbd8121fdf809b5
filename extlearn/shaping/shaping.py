"""Language shaping: the language reward from phi under a shaping form, for Gymnasium and SB3.

The forms (``ShapingConfig.shaping``) are :mod:`extlearn.shaping.forms`, one class each, with what
it pays at each kind of episode end: potential (the default, policy-invariant), kept (LEARN's),
arrive, ratchet and milestone.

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

from dataclasses import asdict, dataclass, fields

import gymnasium as gym
import numpy as np

from extlearn.common.config import Range, check_value, option
from extlearn.shaping.capture import CaptureClipScreens, find_wrapper
from extlearn.shaping.forms import DEFAULT_SHAPING, FORMS, LAM_RANGE, MAX_HOLD, Form, check_form_settings


@dataclass(frozen=True)
class ShapingConfig:
    """How phi becomes the language reward: every way in (run settings, grid specs, ``shaping
    trace``, the Python API) builds one, and each field is checked here, once, with the range its
    run setting declares."""

    lam: float = option(1.0, "weight of the language term (LEARN's lang_coeff); the milestone form's bonus",
                        range=LAM_RANGE)
    gamma: float = option(0.99, "should equal the agent's discount", range=Range(0, 1))
    shaping: str = option(DEFAULT_SHAPING, "the shaping form (extlearn.shaping.forms.FORMS)", choices=tuple(FORMS))
    # The language term fades out over the first `fade` successful episodes: an episode begun
    # after n successes is shaped with lam * max(0, 1 - n / fade). Shaping's job is to find the
    # goal; once the task's own reward comes, the model's noise only competes with it. lam is
    # constant within an episode, so each episode's terms still telescope. 0: never fades.
    fade: int = option(0, "successful episodes over which the term fades out (0: never)",
                       range=Range(0, 10**9, "a whole number of successful episodes"))
    milestone_threshold: float = option(0.5, "the milestone form: phi at or above this ...",
                                        range=Range(0, 1, low_open=True))
    milestone_hold: int = option(1, "... for this many consecutive steps pays the bonus",
                                 range=Range(1, MAX_HOLD, "a whole number of steps"))
    # The arrive form: phi at a lost life's terminal step is -death_cost (in phi's units, so the
    # death costs lambda * death_cost beyond paying back what was banked). 0: phi is zeroed.
    death_cost: float = option(0.0, "the arrive form: phi at a lost life is -C (phi's units)", range=Range(0, 1))

    def __post_init__(self):
        for f in fields(self):
            check_value(ShapingConfig, f.name, getattr(self, f.name))
        check_form_settings(self.shaping, asdict(self), _SHAPING_DEFAULTS)

    def form(self, n_envs: int) -> Form:
        return FORMS[self.shaping](n_envs, self)


_SHAPING_DEFAULTS = {f.name: f.default for f in fields(ShapingConfig)}


class _Shaper:
    """Per-env shaping state for n envs; the wrappers only translate their APIs into this."""

    def __init__(self, potential, config: ShapingConfig):
        self.potential, self.cfg = potential, config
        n = potential.n_envs
        self.form = config.form(n)  # the form's own state: phi of the step before, the episode's high, ...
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
        self.form.reset(i)
        self.env_ret[i] = self.lang_ret[i] = 0.0
        self.length[i] = self.lethal[i] = 0
        self.lam[i] = self.episode_lam()

    def state(self) -> np.ndarray:
        """What the form's next language reward depends on beside phi (``Form.state``)."""
        return self.form.state()

    def step(self, rewards, terminated, truncated, actions, infos: list[dict]) -> np.ndarray:
        """Shaped rewards; writes env_reward, lang_reward, phi, shaping_state (and episode_returns)
        into infos."""
        phi = self.potential.step(actions, infos).astype(np.float64)
        terminated = np.asarray(terminated, dtype=bool)
        success = np.array([bool(info.get("success", False)) for info in infos], dtype=bool)
        phi = self.form.phi_at_end(phi, terminated, success)
        lang = self.form.language(phi, self.lam)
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
                                           "length": int(self.length[i]), "success": bool(success[i]),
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
