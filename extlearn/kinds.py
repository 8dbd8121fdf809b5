"""Reward kinds and phi's scales: the names every layer shares (light: the command line
imports this without torch).

A reward kind is one entry of ``KINDS``: what it needs (an alignment run of which model, an
instruction), which run settings it reads, and how it is shown. Its potential is the class of
the same name in ``extlearn.shaping.potentials.POTENTIALS``. Adding a kind is one line here and
one class there: run identities and the settings a grid hands its runs come from ``reads``.
"""

from __future__ import annotations

from dataclasses import dataclass

from extlearn.common.errors import ExtlearnError

# The run settings (extlearn.rl.args.TrainArgs fields) that only some kinds read. A kind's
# `reads` names those it reads; a run's identity leaves the others out (so a run of a kind is
# the same run whatever they are set to), and a grid hands its runs only the ones they read.
SHAPING_SETTINGS = ("lam", "phi_scale", "phi_floor", "full_window", "lam_fade", "shaping", "milestone_threshold",
                    "milestone_hold", "milestone_fpr", "shaping_obs", "death_cost")
LANGUAGE_SETTINGS = ("instruction", "text", "instruction_task")
# phi against other texts on the same input (extlearn.shaping.contrast): read by the kinds with a reward model
CONTRAST_SETTINGS = ("phi_contrast", "contrast_k", "baseline_text")
KIND_SETTINGS = ("align_model", *LANGUAGE_SETTINGS, *SHAPING_SETTINGS, "phi_smooth", "model_runtime",
                 *CONTRAST_SETTINGS)
# How Ext-LEARN's potential runs its model (extlearn.shaping.runtime): PyTorch, or onnxruntime
# (faster on small batches; P(match) about 1e-6 apart, so another run).
MODEL_RUNTIMES = ("torch", "onnx")


@dataclass(frozen=True)
class RewardKind:
    name: str
    label: str  # in tables and legends
    color: str  # matplotlib colour in the plots
    reads: tuple[str, ...] = SHAPING_SETTINGS  # of KIND_SETTINGS
    model: str | None = None  # the alignment model (extlearn.models.MODELS) whose run it reads
    oracle: bool = False  # reads the game's RAM truth: a control that bounds what a reward model could buy

    def __post_init__(self):
        unknown = set(self.reads) - set(KIND_SETTINGS)
        assert not unknown, f"reward kind {self.name}: reads unknown settings {sorted(unknown)}"
        assert (self.model is not None) == ("align_model" in self.reads), f"reward kind {self.name}: model and reads"

    @property
    def shapes(self) -> bool:  # adds a shaping term at all
        return "lam" in self.reads

    @property
    def language(self) -> bool:  # reads an instruction
        return "instruction" in self.reads

    @property
    def reads_goal(self) -> bool:  # its reward knows the task's goal (its words, or the oracle's solution)
        return self.language or self.oracle


KINDS = {k.name: k for k in (
    RewardKind("none", "ExtOnly (no language)", "tab:gray", reads=()),
    # Control: a potential of the same range that knows nothing (i.i.d. uniform each step).
    RewardKind("random", "random phi (control)", "tab:olive"),
    RewardKind("learn", "Ext+Lang (LEARN)", "tab:blue", model="learn",
               reads=("align_model", *LANGUAGE_SETTINGS, *SHAPING_SETTINGS, *CONTRAST_SETTINGS)),
    # phi_smooth: the mean of its last windows' P(match), read by its sliding window alone
    RewardKind("ext-learn", "Ext-LEARN", "tab:red", model="ext-learn",
               reads=("align_model", *LANGUAGE_SETTINGS, *SHAPING_SETTINGS, "phi_smooth", "model_runtime",
                      *CONTRAST_SETTINGS)),
    # Controls, never product rewards: phi from RAM, the player's progress along the task's
    # stored solution (extlearn/game/solutions/), continuous or cut into milestones.
    RewardKind("oracle-progress", "oracle progress (RAM)", "tab:green", oracle=True),
    RewardKind("oracle-milestones", "oracle milestones (RAM)", "tab:cyan", oracle=True),
)}
REWARD_KINDS = tuple(KINDS)


def reward_kind(name: str) -> RewardKind:
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise ExtlearnError(f"reward kind {name!r}: expected one of {', '.join(REWARD_KINDS)}") from None


# Phi's scales: phi = P(match) (prob), or LEARN's p_related - p_unrelated = 2P - 1 (learn). Named
# "form" before 2026-12-24 (run identities and old specs still say form).
PHI_SCALES = ("learn", "prob")
DEFAULT_PHI_SCALE = "prob"  # measured: bench/potential_form.py (LEARN's scale pays for losing a life)
MAX_SMOOTH = 64  # Ext-LEARN's phi_smooth: at most this many windows (640 emulator frames)
# phi_contrast: none (phi from P(match) alone), contrast (the instruction's softmax probability
# against K distractor texts on the same input) or baseline (sigmoid of its logit minus a generic
# text's); extlearn.shaping.contrast
PHI_CONTRASTS = ("none", "contrast", "baseline")
DEFAULT_CONTRAST_K = 8  # distractors per run
MAX_CONTRAST_K = 256
DEFAULT_BASELINE_TEXT = "the player moves around the room"
