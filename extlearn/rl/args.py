"""The arguments of one PPO run (light: the command line builds its options from them)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields

from extlearn.align.shipped import default_run
from extlearn.common.config import Range, check_value, check_words, option
from extlearn.common.errors import ExtlearnError
from extlearn.data import table_digest
from extlearn.game.forks import FORKS, check_goal, get_fork
from extlearn.kinds import (
    CONTRAST_SETTINGS,
    DEFAULT_BASELINE_TEXT,
    DEFAULT_CONTRAST_K,
    DEFAULT_PHI_SCALE,
    KIND_SETTINGS,
    KINDS,
    MAX_CONTRAST_K,
    MAX_SMOOTH,
    MODEL_RUNTIMES,
    PHI_CONTRASTS,
    PHI_SCALES,
    REWARD_KINDS,
)
from extlearn.rl.presets import PPO_PRESETS
from extlearn.shaping.forms import DEFAULT_SHAPING, FORMS, LAM_RANGE, check_form_settings

MAX_STEPS = 10**9  # agent steps of one run (the paper's runs are 5 * 10**5)


@dataclass
class TrainArgs:
    """One PPO run. The command line (``extlearn rl train``) and the grid spec's settings
    are generated from these fields: their defaults are stated here only."""

    task: int = option(help="task id 1..15", range=Range(1, 10**3))
    out: str = option(help="run folder (resumed if it holds this run's checkpoint)")
    reward: str = option("none", "; ".join(f"{k.name}: {k.label}" for k in KINDS.values()), choices=REWARD_KINDS)
    align_model: str | None = option(None, "alignment run folder (extlearn align train) for learn / ext-learn; "
                                           "ext-learn's default is the model that ships with extlearn")
    instruction: int = option(1, "which of the task's three human instructions (1..3)", choices=(1, 2, 3))
    text: str | None = option(None, "your own instruction, in words (instead of a human one by --instruction)")
    instruction_task: int | None = option(None, "a control: the human instruction (--instruction) of this other "
                                                "task instead of the run's own (the wrong words for the task)",
                                          range=Range(1, 10**3))
    fork: str | None = option(None, "a fork (extlearn/game/forks.py: two goals from one start): episodes end with +1 "
                                    "at either goal, and --task is the goal the run is told (its instruction; the "
                                    "oracle's solution)", choices=tuple(FORKS))
    steps: int = option(500_000, "agent steps to train", range=Range(1, MAX_STEPS))
    seed: int = option(0, "seed of PPO and the envs", range=Range(0, 2**32 - 1))
    preset: str = option("learn", "PPO preset: learn (LEARN's settings), default (RL-Zoo's Atari PPO) or fast "
                                  "(default with 2 epochs)", choices=tuple(PPO_PRESETS))
    lam: float = option(1.0, "language reward weight lambda", range=LAM_RANGE)
    lam_fade: int = option(0, "the language term fades out over the first N successful training episodes: an episode "
                              "begun after n successes is shaped with lambda * max(0, 1 - n/N) (0: never fades)",
                           range=Range(0, MAX_STEPS, "a whole number of episodes"))
    phi_scale: str = option(DEFAULT_PHI_SCALE, "phi's scale: prob (phi = p, measured default) or learn (LEARN's "
                                               "2p - 1); written form before 2026-12-24", choices=PHI_SCALES)
    phi_floor: float = option(0.0, "confident potential: phi = max(0, (p - floor) / (1 - floor)), a bonus only once "
                                   "the model is sure (prob form; 0 = off)", range=Range(0, 1, high_open=True))
    full_window: bool = option(False, "Ext-LEARN: phi = 0 until the window holds 15 real frames (instead of repeating "
                                      "its oldest frame, which the model never saw in training)")
    phi_smooth: int = option(1, "Ext-LEARN: P(match) as the mean of the episode's last N windows (1: the latest "
                                "alone); neighbouring windows differ by noise as much as by progress",
                            range=Range(1, MAX_SMOOTH, "a whole number of windows"))
    model_runtime: str = option("torch", "Ext-LEARN: how its model scores the windows: torch (PyTorch, as trained) "
                                         "or onnx (onnxruntime, faster; P(match) about 1e-6 apart, so another run)",
                                choices=MODEL_RUNTIMES)
    phi_contrast: str = option("none", "reward models: P(match) taken against other texts on the same input: none "
                                       "(P(match) alone), contrast (the instruction's softmax probability against "
                                       "--contrast-k narrator descriptions of other segments of the task's room, drawn "
                                       "by --seed) or baseline (sigmoid of its logit minus --baseline-text's)",
                               choices=PHI_CONTRASTS)
    contrast_k: int = option(DEFAULT_CONTRAST_K, "phi_contrast contrast: how many distractor texts",
                             range=Range(1, MAX_CONTRAST_K, "a whole number of texts"))
    baseline_text: str = option(DEFAULT_BASELINE_TEXT, "phi_contrast baseline: the generic text whose logit is taken "
                                                       "off the instruction's")
    shaping: str = option(DEFAULT_SHAPING, "shaping form: potential (lambda (gamma phi' - phi), phi = 0 at "
                                           "termination), kept (the same, phi kept at termination: LEARN's), arrive "
                                           "(the same, phi kept at the goal and the time limit, zeroed at a lost "
                                           "life), ratchet (lambda x each new episode high of phi) or milestone (a "
                                           "one-off bonus lambda)", choices=tuple(FORMS))
    death_cost: float = option(0.0, "arrive form: phi at a lost life is -C instead of 0, so a death costs lambda * C "
                                    "beyond paying back what was banked (in [0, 1]; 0: off)", range=Range(0, 1))
    milestone_threshold: float = option(0.5, "milestone form: phi at or above this (in (0, 1]) ...",
                                        range=Range(0, 1, low_open=True))
    milestone_hold: int = option(1, "... for this many consecutive steps pays the bonus, once per episode",
                                 range=Range(1, 1000, "a whole number of steps"))
    milestone_fpr: float = option(0.0, "milestone form: set the threshold on the agent's kind of play instead, "
                                       "phi's (1 - F) quantile over random-action play from the task's start "
                                       "(no goal knowledge; 0: --milestone-threshold)",
                                  range=Range(0, 1, high_open=True))
    shaping_obs: bool = option(False, "the policy and its critic also see the shaping form's own state beside the "
                                      "screen: phi of the step before (potential, kept, arrive), the episode's high "
                                      "(ratchet), the hold done and the bonus paid (milestone)")
    normalize_advantage: bool = option(True, "PPO's per-minibatch advantage normalisation")
    learn_dir: str = option("", "LEARN's data folder (game_state_ckpts/, test_lang_data.pkl)", flag=False)
    eval_steps: int = option(10_000, "final-policy evaluation length (0: none)", range=Range(0, MAX_STEPS))
    checkpoint_every: int = option(25_000, "steps between checkpoints", range=Range(1, MAX_STEPS))

    def __post_init__(self):
        if self.align_model is None and self.reward in KINDS and KINDS[self.reward].model:
            self.align_model = default_run(self.reward)  # None where no model ships: refused when it is loaded

    def check(self) -> TrainArgs:
        """Every field's type and range, one line naming the field on the first that is wrong."""
        for f in fields(self):
            if f.name not in ("out", "learn_dir"):
                check_value(TrainArgs, f.name, getattr(self, f.name), "run settings")
        kind = KINDS.get(self.reward)
        if kind is not None and not kind.model and self.align_model:
            raise ExtlearnError(f"{self.align_model}: reward {self.reward} reads no alignment run",
                                setting="align_model")
        if kind is not None and not kind.shapes and self.shaping != DEFAULT_SHAPING:
            raise ExtlearnError(f"{self.shaping}: reward {self.reward} adds no shaping term", setting="shaping")
        if kind is not None and not kind.shapes and self.shaping_obs:
            raise ExtlearnError(f"is for a reward that shapes: reward {self.reward} adds no shaping term",
                                setting="shaping_obs")
        check_form_settings(self.shaping, asdict(self), _DEFAULTS)
        if self.instruction_task is not None and kind is not None and not kind.language:
            raise ExtlearnError(f"{self.instruction_task}: reward {self.reward} reads no instruction",
                                setting="instruction_task")
        if self.instruction_task is not None and self.text is not None:
            raise ExtlearnError("is another task's human instruction; not with text", setting="instruction_task")
        if self.instruction_task is not None and self.instruction_task == self.task:
            raise ExtlearnError(f"{self.instruction_task}: is the run's own task (a control reads another's)",
                                setting="instruction_task")
        if self.fork is not None:
            check_goal(get_fork(self.fork), self.task)
            if self.instruction_task is not None:
                raise ExtlearnError("is a wrong-words control; not with fork (a fork run is told its task's goal: "
                                    "set task to the other goal)", setting="instruction_task")
        self._check_contrast(kind)
        if self.milestone_fpr and self.milestone_threshold != _DEFAULTS["milestone_threshold"]:
            raise ExtlearnError("a threshold is set by milestone_threshold or by milestone_fpr, not both",
                                setting="milestone_fpr")
        return self

    def _check_contrast(self, kind) -> None:
        check_words(self.baseline_text, "baseline_text")
        if self.phi_contrast != "none" and kind is not None and "phi_contrast" not in kind.reads:
            raise ExtlearnError(f"{self.phi_contrast}: reward {self.reward} reads no reward model to contrast texts "
                                "with", setting="phi_contrast")
        for name, needs in (("contrast_k", "contrast"), ("baseline_text", "baseline")):
            if getattr(self, name) != _DEFAULTS[name] and self.phi_contrast != needs:
                raise ExtlearnError(f"is for phi_contrast {needs}, not {self.phi_contrast}", setting=name)

    def shaping_config(self, gamma: float):
        """The run's ``ShapingConfig`` (its gamma the agent's): the one place its numbers are checked."""
        from extlearn.shaping.shaping import ShapingConfig

        return ShapingConfig(lam=self.lam, gamma=gamma, shaping=self.shaping, fade=self.lam_fade,
                             milestone_threshold=self.milestone_threshold, milestone_hold=self.milestone_hold,
                             death_cost=self.death_cost)

    def identity(self) -> dict:
        """What makes two runs the same run (where they are written is not part of it)."""
        d = asdict(self)
        for where in ("out", "learn_dir", "checkpoint_every"):
            d.pop(where)
        for name in _OMITTED_AT_DEFAULT:  # runs from before these settings keep their ids
            if d[name] == _DEFAULTS[name]:
                d.pop(name)
        kind = KINDS.get(self.reward)
        if kind is None:
            return as_hashed(d)
        for name in KIND_SETTINGS:  # a setting the kind does not read: the same run whatever it is
            if name not in kind.reads:
                if name in _NONE_WHEN_UNREAD:
                    d[name] = None
                else:
                    d.pop(name, None)
        if "align_model" in kind.reads and self.align_model:
            from extlearn.align.checkpoint import model_digest

            # the model's content, so a model rebuilt at the same path is another run and the
            # same model elsewhere the same run; a folder without a model stays a path (refused
            # before training starts)
            d["align_model"] = model_digest(self.align_model) or self.align_model
        if "text" in kind.reads and self.text is not None:
            d["instruction"] = None  # the words are the instruction
        if "phi_contrast" in kind.reads and self.phi_contrast == "contrast":
            # the distractors' table by content, as the model is: a table written again differently
            # makes other runs
            d["room_texts"] = table_digest()
        return as_hashed(d)


# Unread settings written as null rather than left out: ids from before `reads` keep their hash.
_NONE_WHEN_UNREAD = ("align_model", "instruction", "lam", "phi_scale")
_OMITTED_AT_DEFAULT = ("text", "instruction_task", "phi_floor", "full_window", "phi_smooth", "normalize_advantage",
                       "lam_fade", "shaping",
                       "milestone_threshold", "milestone_hold", "milestone_fpr", "model_runtime", "shaping_obs",
                       "death_cost", "fork", *CONTRAST_SETTINGS)
_DEFAULTS = {f.name: f.default for f in fields(TrainArgs)}
# Settings a grid spec gives for all its runs (the rest are the grid's axes or where it writes).
GRID_SETTINGS = tuple(f.name for f in fields(TrainArgs)
                      if f.name not in ("task", "out", "reward", "align_model", "instruction", "seed", "learn_dir",
                                        "checkpoint_every", "instruction_task", "fork"))


def as_hashed(d: dict) -> dict:
    """Settings under the names run ids and grid hashes were first made with (the one place they
    are translated): phi_scale was ``form``, the kept form ``zero_at_termination = false``."""
    d = {("form" if k == "phi_scale" else k): v for k, v in d.items()}
    if d.get("shaping") == "kept":
        d.pop("shaping")
        d["zero_at_termination"] = False
    return d


def legacy_settings(d: dict, where: str) -> dict:
    """Run settings as older records and specs wrote them, in today's names: phi_scale was
    ``form``; the kept form was ``zero_at_termination = false`` (true: the potential form)."""
    if "form" in d:
        if "phi_scale" in d:
            raise ExtlearnError(f"{where}: form is phi_scale's old name: give one of them")
        d = {("phi_scale" if k == "form" else k): v for k, v in d.items()}
    if "zero_at_termination" not in d:
        return d

    d = dict(d)
    zero = d.pop("zero_at_termination")
    if not isinstance(zero, bool):
        raise ExtlearnError(f"{where}: zero_at_termination must be a boolean, not {zero!r}")
    if not zero:
        if d.get("shaping", "kept") != "kept":
            raise ExtlearnError(f"{where}: zero_at_termination = false is the kept form, "
                                f"but shaping is {d['shaping']!r}")
        d["shaping"] = "kept"
    return d


def check_text(text: str | None, reward: str, where: str = "text") -> str | None:
    """An own instruction: words, for a reward kind that reads them."""
    if text is None:
        return None
    text = check_words(text, where)
    if not KINDS[reward].language:
        raise ExtlearnError(f"{where}: reward {reward} reads no instruction")
    return text


def identity_run_id(ident: dict) -> str:
    """A run's id from its identity alone (``TrainArgs.identity()``, as every record stores it):
    task, kind, words and seed, then the identity's hash. So a record proves its own name: a pack's
    member or a run folder named for another run is told apart (``extlearn.rl.records.check_run_name``)."""
    language = KINDS[ident["reward"]].language
    instruction = ("-text" if ident.get("text") is not None else f"-i{ident.get('instruction')}") if language else ""
    if language and ident.get("instruction_task") is not None:
        instruction += f"of{ident['instruction_task']:02d}"  # t05-ext-learn-i1of07: task 7's words on task 5
    fork = f"-{ident['fork']}" if ident.get("fork") is not None else ""  # t04-f4-5-ext-learn-i1-s0: told 4 in fork 4/5
    head = f"t{ident['task']:02d}{fork}-{ident['reward']}{instruction}-s{ident['seed']}"
    return head + "-" + hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:10]
