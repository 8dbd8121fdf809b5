"""What the agent is paid for: phi and the language reward along an episode, as numbers and
as a picture (curves over a strip of the frames they were computed on)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from extlearn.common.config import Range, check_value, option
from extlearn.game.env import make_env, replay_preset
from extlearn.game.solutions import load_solution
from extlearn.kinds import DEFAULT_PHI_SCALE, PHI_SCALES
from extlearn.shaping.forms import DEFAULT_SHAPING, FORMS, LAM_RANGE

if TYPE_CHECKING:
    from extlearn.shaping.shaping import ShapingConfig


@dataclass
class TraceArgs:
    """``extlearn shaping trace``: its options are generated from these fields."""

    task: int = option(help="task id 1..15")
    out: str = option(help="PNG file")
    align_model: str | None = option(None, "alignment run folder (extlearn align train); default: the default "
                                           "recipe's Ext-LEARN model (reward model 3, shipped)")
    instruction: int = option(1, "which of the task's human instructions (1..3)", choices=(1, 2, 3))
    text: str | None = option(None, "your own instruction, in words (instead of --instruction)")
    lam: float = option(1.0, "language reward weight lambda", range=LAM_RANGE)
    phi_scale: str = option(DEFAULT_PHI_SCALE, "phi's scale: prob (p) or learn (2p - 1)", choices=PHI_SCALES)
    shaping: str = option(DEFAULT_SHAPING, "shaping form the language reward is drawn under (as rl train's "
                                           "--shaping)", choices=tuple(FORMS))
    seed: int = option(0, "seed of the random episode", range=Range(0, 2**32 - 1))
    random_steps: int = option(200, "agent steps of the random episode",
                               range=Range(1, 100_000, "a number of agent steps"))

    def check(self) -> TraceArgs:
        for f in fields(self):
            check_value(TraceArgs, f.name, getattr(self, f.name), "trace settings")
        return self


@dataclass
class Trace:
    title: str
    phi: np.ndarray  # after each agent step (at a terminal step as the shaping form sets it)
    lang: np.ndarray  # the language reward of each step under the shaping form
    frames: list  # RGB screen after each agent step
    success: bool


def play(task_id: int, ckpt_dir, potential, actions=None, frameskip: int = 4, noops: int = 9, seed: int = 0,
         max_steps: int = 400, shaping: ShapingConfig | None = None, title: str = "") -> Trace:
    """An episode under the deterministic preset: ``actions`` replayed, or uniform random ones,
    shaped as ``shaping`` says (default: the potential form, lambda = 1)."""
    from extlearn.shaping.shaping import LanguageShaping, ShapingConfig

    preset = replay_preset(frameskip, noops)
    env = LanguageShaping(make_env(task_id, ckpt_dir, preset), potential, shaping or ShapingConfig())
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    ale = env.unwrapped.ale
    phi, lang, frames, info = [], [], [], {}
    for k in range(len(actions) if actions is not None else max_steps):
        a = int(actions[k]) if actions is not None else int(rng.integers(0, 18))
        _, _, terminated, truncated, info = env.step(a)
        phi.append(info["phi"])
        lang.append(info["lang_reward"])
        frames.append(ale.getScreenRGB())
        if terminated or truncated:
            break
    env.close()
    return Trace(title, np.array(phi), np.array(lang), frames, bool(info.get("success", False)))


def solution_trace(task_id: int, ckpt_dir, potential, title: str | None = None, **kw) -> Trace:
    rec = load_solution(task_id)
    return play(task_id, ckpt_dir, potential, rec["actions"], rec["frameskip"], rec["noops"],
                title=title or f"task {task_id}: stored solution", **kw)


def plot(traces: list[Trace], out: str | Path, heading: str = "", strip: int = 6) -> Path:
    """One column per trace: phi and the language reward over agent steps, above a strip of
    ``strip`` frames (none when 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6.5 * len(traces), 6.2 if strip else 3.6))
    grid = fig.add_gridspec(2 if strip else 1, len(traces), height_ratios=[2.2, 1] if strip else [1])
    for c, t in enumerate(traces):
        ax = fig.add_subplot(grid[0, c])
        steps = np.arange(1, len(t.phi) + 1)
        ax.plot(steps, t.phi, label="phi (potential)", color="tab:blue")
        ax.bar(steps, t.lang, label="language reward", color="tab:orange", alpha=0.6, width=1.0)
        ax.axhline(0, color="gray", lw=0.5)
        ax.set_title(f"{t.title} ({'success' if t.success else 'no success'}, {len(t.phi)} steps)", fontsize=10)
        ax.set_xlabel("agent step")
        ax.set_xlim(0.5, len(t.phi) + 0.5)
        ax.legend(fontsize=8, loc="lower left")
        if not strip:
            continue
        sub = grid[1, c].subgridspec(1, strip, wspace=0.05)
        for j, k in enumerate(np.linspace(0, len(t.frames) - 1, strip).round().astype(int)):
            fa = fig.add_subplot(sub[0, j])
            fa.imshow(t.frames[k])
            fa.set_axis_off()
            fa.set_title(f"step {k + 1}", fontsize=7)
    if heading:
        fig.suptitle(heading, fontsize=11)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out
