"""Shaping forms: how phi becomes the language reward, one small class per form.

Each form keeps its own per-env state (what its next reward depends on beside phi), says what it
pays at each kind of episode end (``pays``: the table of docs/shaping.md), and names the settings
only it reads (``own``: any other form refuses them). ``FORMS`` is the registry: the command
line's choices, the settings' checks and the wrappers all read it. Adding a form is a class
here and a line in ``FORMS`` (docs/extending.md, "a new shaping form").

The forms:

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

phi at a step is the potential's (ExtLearnPotential, the RAM oracle, ...); ``lam`` is each env's
episode's weight (``ShapingConfig.lam``, faded by ``fade``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from extlearn.common.config import Range
from extlearn.common.errors import ExtlearnError

# lambda, the language term's weight: the one range every way in checks (run settings, grid specs,
# `shaping trace`, ShapingConfig in the Python API)
LAM_RANGE = Range(0, 1000)
MAX_HOLD = 1000  # milestone_hold: steps (an episode's length at most)
EPISODE_ENDS = ("success", "lost life", "time limit")


class Form:
    name: ClassVar[str]
    summary: ClassVar[str]  # one line, for --help and docs
    pays: ClassVar[dict[str, str]]  # what an episode's language terms sum to, at each kind of end
    own: ClassVar[tuple[str, ...]] = ()  # settings only this form reads (ShapingConfig / TrainArgs fields)

    def __init__(self, n_envs: int, cfg):
        self.cfg = cfg
        self.prev = np.zeros(n_envs, dtype=np.float64)  # phi of the step before

    def reset(self, i: int) -> None:
        self.prev[i] = 0.0

    def phi_at_end(self, phi: np.ndarray, terminated: np.ndarray, success: np.ndarray) -> np.ndarray:
        """phi as the form counts it (a terminal step may count as another phi)."""
        return phi

    def language(self, phi: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """This step's language reward (potential-based: lam * (gamma * phi - phi of the step before))."""
        lang = lam * (self.cfg.gamma * phi - self.prev)
        self.prev = phi
        return lang

    def state(self) -> np.ndarray:
        """What the next language reward depends on beside phi (0 at an episode's start)."""
        return self.prev.copy()


class Potential(Form):
    name = "potential"
    summary = "lambda (gamma phi' - phi), phi = 0 at termination: policy-invariant (Ng et al., 1999)"
    pays = {"success": "about 0 (the terms telescope)", "lost life": "about 0", "time limit": "about lambda phi_T"}

    def phi_at_end(self, phi, terminated, success):
        return np.where(terminated, 0.0, phi)


class Kept(Form):
    name = "kept"
    summary = "the same, phi kept at termination (LEARN's): not policy-invariant"
    pays = {"success": "about lambda phi_T", "lost life": "about lambda phi_T (bank and die)",
            "time limit": "about lambda phi_T"}


class Arrive(Form):
    name = "arrive"
    summary = "the same, phi kept at the goal and the time limit, zeroed (or -death_cost) at a lost life"
    pays = {"success": "about lambda phi_T", "lost life": "about 0 (-lambda death_cost)",
            "time limit": "about lambda phi_T"}
    own = ("death_cost",)

    def phi_at_end(self, phi, terminated, success):
        return np.where(terminated & ~success, -self.cfg.death_cost, phi)  # a terminal step not a success: a death


class Ratchet(Form):
    name = "ratchet"
    summary = "lambda x each new episode high of phi: never negative, never paid back (not potential-based)"
    pays = {"success": "lambda x the episode's high", "lost life": "lambda x the episode's high",
            "time limit": "lambda x the episode's high"}

    def __init__(self, n_envs, cfg):
        super().__init__(n_envs, cfg)
        self.high = np.zeros(n_envs, dtype=np.float64)  # the episode's highest phi so far

    def reset(self, i):
        self.high[i] = 0.0

    def language(self, phi, lam):
        gain = np.maximum(0.0, phi - self.high)
        self.high = np.maximum(self.high, phi)
        return lam * gain

    def state(self):
        return self.high.copy()


class Milestone(Form):
    name = "milestone"
    summary = "a one-off bonus lambda once phi has stayed >= milestone_threshold for milestone_hold steps"
    pays = {"success": "lambda if the milestone was reached, else 0", "lost life": "the same",
            "time limit": "the same"}
    own = ("milestone_threshold", "milestone_hold", "milestone_fpr")

    def __init__(self, n_envs, cfg):
        super().__init__(n_envs, cfg)
        self.held = np.zeros(n_envs, dtype=np.int64)  # consecutive steps at or above the threshold
        self.paid = np.zeros(n_envs, dtype=bool)  # the episode's bonus paid

    def reset(self, i):
        self.held[i], self.paid[i] = 0, False

    def language(self, phi, lam):
        self.held = np.where(phi >= self.cfg.milestone_threshold, self.held + 1, 0)
        fire = (self.held >= self.cfg.milestone_hold) & ~self.paid
        self.paid |= fire
        return np.where(fire, lam, 0.0)

    def state(self):  # the share of the hold done, and 1 once the bonus is paid
        return np.where(self.paid, 1.0, self.held / self.cfg.milestone_hold)


FORMS: dict[str, type[Form]] = {f.name: f for f in (Potential, Kept, Arrive, Ratchet, Milestone)}
DEFAULT_SHAPING = "potential"
assert all(set(f.pays) == set(EPISODE_ENDS) for f in FORMS.values())


def check_form_settings(shaping: str, values: dict, defaults: dict) -> None:
    """Refuses a setting in ``values`` that only another form reads, set away from its default
    (``--death-cost`` under kept); a form whose name is unknown is refused by the choices."""
    mine = FORMS[shaping].own if shaping in FORMS else ()
    for form in FORMS.values():
        for name in form.own:
            if name not in mine and name in values and values[name] != defaults[name]:
                raise ExtlearnError(f"set for the {form.name} form only (shaping = {form.name}), not {shaping}",
                                    setting=name)
