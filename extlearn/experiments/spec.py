"""A grid spec: tasks x reward kinds x instructions x seeds, one budget and preset, as TOML.

    name = "verify"
    tasks = [4, 6, 11, 14]
    rewards = ["none", "learn", "ext-learn"]
    instructions = [1]        # used by learn / ext-learn; "none" runs once per seed
    seeds = [0, 1]
    steps = 100000
    preset = "default"        # PPO preset (extlearn/rl/presets.py)
    eval_steps = 10000
    lam = 1.0
    form = "prob"
    learn_dir = "../shared/data/learn"   # or $EXTLEARN_LEARN_DIR

    [align_models]            # relative paths are relative to this file
    learn = "runs/learn"
    ext-learn = "runs/ext-learn"

A run's identity is a stable hash of its arguments (where it is written excluded), so the same
run in two grids has the same id, and a run already finished is never run again.
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from extlearn.errors import ExtlearnError
from extlearn.rl.train import TrainArgs


@dataclass
class GridSpec:
    tasks: list[int]
    rewards: list[str]
    seeds: list[int]
    steps: int
    instructions: list[int] = field(default_factory=lambda: [1])
    preset: str = "learn"
    eval_steps: int = 10_000
    lam: float = 1.0
    form: str = "prob"
    align_models: dict[str, str] = field(default_factory=dict)
    learn_dir: str = ""
    name: str = "grid"

    def validate(self, where: str = "spec") -> "GridSpec":
        from extlearn.game.tasks import TASKS
        from extlearn.rl.presets import PPO_PRESETS
        from extlearn.shaping import REWARD_KINDS

        def fail(msg):
            raise ExtlearnError(f"{where}: {msg}")

        for name, values in (("tasks", self.tasks), ("rewards", self.rewards), ("seeds", self.seeds),
                             ("instructions", self.instructions)):
            if not isinstance(values, list) or not values:
                fail(f"{name} must be a non-empty list")
        for t in self.tasks:
            if t not in TASKS:
                fail(f"unknown task {t!r} (expected 1..{len(TASKS)})")
        for r in self.rewards:
            if r not in REWARD_KINDS:
                fail(f"unknown reward kind {r!r} (expected {', '.join(REWARD_KINDS)})")
            if r != "none" and r not in self.align_models:
                fail(f"reward {r!r} needs align_models.{r} (an alignment run folder)")
        for k in self.instructions:
            if k not in (1, 2, 3):
                fail(f"instruction {k!r} out of range (1..3)")
        if self.preset not in PPO_PRESETS:
            fail(f"unknown preset {self.preset!r} (expected {', '.join(PPO_PRESETS)})")
        if not isinstance(self.steps, int) or self.steps < 1:
            fail(f"steps must be a positive integer, not {self.steps!r}")
        return self

    def runs(self) -> list[TrainArgs]:
        out = []
        for task in self.tasks:
            for reward in self.rewards:
                for k in ([None] if reward == "none" else self.instructions):
                    for seed in self.seeds:
                        out.append(TrainArgs(task=task, out="", reward=reward, align_model=self.align_models.get(reward)
                                             if reward != "none" else None, instruction=k or 1, steps=self.steps,
                                             seed=seed, preset=self.preset, lam=self.lam, form=self.form,
                                             learn_dir=self.learn_dir, eval_steps=self.eval_steps))
        return out

    def digest(self) -> str:
        d = asdict(self)
        d.pop("learn_dir")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def run_id(args: TrainArgs) -> str:
    ident = args.identity()
    head = f"t{args.task:02d}-{args.reward}" + (f"-i{args.instruction}" if args.reward != "none" else "") + f"-s{args.seed}"
    return head + "-" + hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:10]


def load_spec(path: str | Path) -> GridSpec:
    path = Path(path)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such grid spec (a TOML file; see extlearn/experiments/spec.py)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ExtlearnError(f"{path}: not valid TOML ({e})") from None
    known = set(GridSpec.__dataclass_fields__)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ExtlearnError(f"{path}: unknown key(s) {', '.join(unknown)} (expected {', '.join(sorted(known))})")
    missing = [k for k in ("tasks", "rewards", "seeds", "steps") if k not in raw]
    if missing:
        raise ExtlearnError(f"{path}: missing key(s) {', '.join(missing)}")
    here = path.resolve().parent
    raw["align_models"] = {k: str((here / v).resolve()) for k, v in raw.get("align_models", {}).items()}
    learn_dir = raw.get("learn_dir") or os.environ.get("EXTLEARN_LEARN_DIR", "")
    raw["learn_dir"] = str((here / learn_dir).resolve()) if learn_dir else ""
    return GridSpec(**raw).validate(str(path))
