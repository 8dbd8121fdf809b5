"""A grid spec: tasks x reward kinds x instructions x seeds, one budget and preset, as TOML.

    name = "verify"
    tasks = [4, 6, 11, 14]
    rewards = ["none", "learn", "ext-learn"]
    instructions = [1]        # used by learn / ext-learn; none and random run once per seed
    seeds = [0, 1]
    steps = 100000
    preset = "default"        # PPO preset (extlearn/rl/presets.py)
    eval_steps = 10000
    lam = 1.0                 # any field of extlearn.rl.args.TrainArgs but the axes: phi_scale,
    phi_scale = "prob"        # lam_fade, phi_floor, full_window, phi_smooth, shaping, normalize_advantage, ...
    learn_dir = "../shared/data/learn"   # or $EXTLEARN_LEARN_DIR
    recipe = "ext-learn-v3-kept"  # a named recipe (extlearn/recipes.py): its settings and model where
                                  # the spec gives none; left out, the spec's settings are all there is

    [align_models]            # relative paths are relative to this file
    learn = "runs/learn"
    ext-learn = "runs/ext-learn"  # left out: the Ext-LEARN model that ships with extlearn

    [instruction_tasks]       # a control: each task's language runs read another task's instruction
    4 = 6                     # (every task of the grid named; left out: each reads its own)
    6 = 11
    11 = 14
    14 = 4

A fork grid (``extlearn.experiments.forks``) names forks instead of tasks; its tasks are the forks'
goals, and a kind whose reward knows the goal runs told each goal, the others once (told the first)::

    forks = ["f1-2", "f4-5", "f7-8"]   # extlearn/game/forks.py; no tasks key (a fork grid's tasks
    rewards = ["none", "ext-learn", "oracle-progress"]   # are its forks' goals)

A recipe fills in settings only: a spec naming one and a spec writing out its settings are the
same grid, with the same hash and run ids.

A run's identity is a stable hash of its arguments (where it is written excluded), so the same
run in two grids has the same id, and a run already finished is never run again. A grid holds
at most 100,000 runs (``MAX_RUNS``), checked from the axes' lengths before anything else.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from extlearn.align.shipped import default_run
from extlearn.common.config import check_value
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import MAX_JSON_BYTES, read_bounded
from extlearn.experiments.forks import fork_cells
from extlearn.game.forks import FORKS, get_fork
from extlearn.game.tasks import TASKS, start_ram
from extlearn.kinds import CONTRAST_SETTINGS, KINDS, REWARD_KINDS
from extlearn.recipes import get_recipe
from extlearn.rl.args import GRID_SETTINGS, TrainArgs, as_hashed, check_text, identity_run_id, legacy_settings

# The spec's own keys: its axes, where its inputs are, and its name. Every other key is a
# setting of all its runs: a field of TrainArgs (GRID_SETTINGS), default and check from there.
_AXES = ("tasks", "rewards", "seeds", "instructions")
MAX_RUNS = 100_000  # runs of one grid (tasks x kinds x instructions x seeds); the committed ones hold at most 80
# Written into the hash whatever their value (grids from before other settings keep their hash).
_ALWAYS_HASHED = ("preset", "eval_steps", "lam", "phi_scale")


@dataclass
class GridSpec:
    tasks: list[int]
    rewards: list[str]
    seeds: list[int]
    steps: int
    instructions: list[int] = field(default_factory=lambda: [1])
    align_models: dict[str, str] = field(default_factory=dict)
    instruction_tasks: dict[int, int] = field(default_factory=dict)  # task: the task whose words it reads
    learn_dir: str = ""
    name: str = "grid"
    settings: dict = field(default_factory=dict)  # TrainArgs fields (GRID_SETTINGS) given by the spec
    recipe: str | None = None  # the named recipe it was filled in from (not in its hash: its settings are)
    forks: list[str] = field(default_factory=list)  # a fork grid's forks (extlearn.game.forks); [] for tasks

    def __post_init__(self):
        if self.tasks == [] and isinstance(self.forks, list) and self.forks and all(
                isinstance(f, str) and f in FORKS for f in self.forks):
            self.tasks = [g for f in self.forks for g in FORKS[f].goals]  # a fork grid's tasks: its forks' goals
        # a kind whose model ships with extlearn reads it unless the spec names another; it is
        # named here, so the grid's hash holds the model as explicit ones do
        if not isinstance(self.rewards, list) or not isinstance(self.align_models, dict):
            return  # refused by validate(), with the key named
        shipped = {r: default_run(r) for r in self.rewards if isinstance(r, str) and r not in self.align_models}
        self.align_models = {**self.align_models, **{r: run for r, run in shipped.items() if run is not None}}

    def setting(self, name: str):
        return self.settings.get(name, _RUN_DEFAULTS[name])

    def validate(self, where: str = "spec") -> GridSpec:
        """Its axes, settings and every run's ranges, before anything is written; one line
        naming ``where`` (the spec's file) and the first key that is wrong."""
        try:
            self._check_forks()
            self._check_axes()
            self._check_settings()
            for run in self.runs():  # every run's ranges
                run.check()
        except ExtlearnError as e:
            raise ExtlearnError(f"{where}: {e}") from None
        return self

    def size(self) -> int:
        """The runs the grid holds, as :meth:`runs` counts them, from its axes' lengths alone."""
        text = self.setting("text") if isinstance(self.settings, dict) else None

        def words(r) -> int:
            kind = KINDS.get(r) if isinstance(r, str) else None
            return len(self.instructions) if kind is not None and kind.language and text is None else 1

        def tasks(r) -> int:  # a fork grid: each fork's two goals for a kind told them, its first for the others
            kind = KINDS.get(r) if isinstance(r, str) else None
            if not self.forks:
                return len(self.tasks)
            return len(self.forks) * (2 if kind is not None and kind.reads_goal else 1)

        return len(self.seeds) * sum(words(r) * tasks(r) for r in self.rewards)

    def _check_axes(self) -> None:
        # the size first, from the lengths alone: a spec of 10^6 seeds is refused at once, not
        # after minutes of checking each run
        if all(isinstance(getattr(self, n), list) for n in (*_AXES, "forks")) and (n := self.size()) > MAX_RUNS:
            raise ExtlearnError(f"{n:,} runs; a grid holds at most {MAX_RUNS:,} (split it into several grids)")
        for name in _AXES:
            values = getattr(self, name)
            if not isinstance(values, list) or not values:
                raise ExtlearnError(f"{name} must be a non-empty list")
            want = str if name == "rewards" else int
            if any(isinstance(v, bool) or not isinstance(v, want) for v in values):
                raise ExtlearnError(f"{name} must hold {'strings' if want is str else 'integers'} only ({values!r})")
            if len(set(map(repr, values))) != len(values):
                raise ExtlearnError(f"{name} holds a value twice ({values!r}): the same run would be trained twice")
        if unknown := [t for t in self.tasks if t not in TASKS]:
            raise ExtlearnError(f"unknown task {unknown[0]!r} (expected 1..{len(TASKS)})")
        for r in self.rewards:
            if r not in REWARD_KINDS:
                raise ExtlearnError(f"unknown reward kind {r!r} (expected {', '.join(REWARD_KINDS)})")
            if KINDS[r].model and r not in self.align_models:
                raise ExtlearnError(f"reward {r!r} needs align_models.{r} (an alignment run folder; none ships for it)")
        if wrong := [k for k in self.instructions if k not in (1, 2, 3)]:
            raise ExtlearnError(f"instruction {wrong[0]!r} out of range (1..3)")
        if self.instruction_tasks:
            if sorted(self.instruction_tasks) != sorted(self.tasks):
                raise ExtlearnError(f"instruction_tasks names tasks {sorted(self.instruction_tasks)}; expected each "
                                    f"task of the grid once ({sorted(self.tasks)})")
            if unknown := [t for t in self.instruction_tasks.values() if t not in TASKS]:
                raise ExtlearnError(f"instruction_tasks: unknown task {unknown[0]!r} (expected 1..{len(TASKS)})")
            if not any(KINDS[r].language for r in self.rewards):
                raise ExtlearnError(f"instruction_tasks: no reward kind of this grid reads an instruction "
                                    f"({', '.join(self.rewards)})")

    def _check_forks(self) -> None:
        """A fork grid: known forks, each once; its tasks are their goals (a single-goal task is refused)."""
        if self.forks == []:
            return  # a grid of tasks
        if not isinstance(self.forks, list):
            raise ExtlearnError("forks must be a list of fork ids")
        for f in self.forks:
            if isinstance(f, int) and not isinstance(f, bool):
                raise ExtlearnError(f"forks: {f} is a task, not a fork (a fork has two goals from one start: "
                                    f"{', '.join(FORKS)})")
            try:
                get_fork(f)
            except ExtlearnError as e:
                raise ExtlearnError(f"forks: {e}") from None
        if len(set(self.forks)) != len(self.forks):
            raise ExtlearnError(f"forks holds a fork twice ({self.forks!r}): the same run would be trained twice")
        goals = [g for f in self.forks for g in FORKS[f].goals]
        if single := [t for t in (self.tasks if isinstance(self.tasks, list) else []) if t not in goals]:
            raise ExtlearnError(f"tasks: task {single[0]} is a single-goal task, a goal of none of the grid's forks "
                                f"({', '.join(self.forks)}); a fork grid's tasks are its forks' goals: leave tasks out")
        if sorted(self.tasks) != sorted(goals):
            raise ExtlearnError(f"tasks {self.tasks!r}: a fork grid's tasks are its forks' goals ({goals}): leave "
                                "tasks out")
        if self.instruction_tasks:
            raise ExtlearnError("instruction_tasks: not with forks (a fork run is told one of its fork's goals)")
        if self.setting("text") is not None:
            raise ExtlearnError("text: not with forks (told A and told B would read the same words)")

    def _check_settings(self) -> None:
        check_value(TrainArgs, "steps", self.steps)
        for name, value in self.settings.items():
            if name not in GRID_SETTINGS or name == "steps":
                raise ExtlearnError(f"unknown key {name!r}")
            check_value(TrainArgs, name, value)
        if self.instruction_tasks and self.setting("text") is not None:
            raise ExtlearnError("instruction_tasks: not with text (the words are text's or another task's)")
        if self.setting("text") is not None and not any(KINDS[r].language for r in self.rewards):
            raise ExtlearnError(f"text: no reward kind of this grid reads an instruction ({', '.join(self.rewards)})")
        for r in self.rewards:
            if KINDS[r].language:
                check_text(self.setting("text"), r, "text")

    def check_inputs(self, where: str = "spec") -> GridSpec:
        """What every run reads, once, before a grid folder is written: LEARN's start states
        and each reward model (a run that could only fail is refused here, not 80 times)."""
        from extlearn.align.checkpoint import load_model

        def fail(msg):
            raise ExtlearnError(f"{where}: {msg}")

        if not self.learn_dir:
            fail("learn_dir is not set (LEARN's data folder; or set $EXTLEARN_LEARN_DIR)")
        if not (Path(self.learn_dir) / "game_state_ckpts").is_dir():
            fail(f"learn_dir {self.learn_dir}: no game_state_ckpts/ (expected LEARN's data folder)")
        for t in self.tasks:  # each task's start state once, header checked (not a traceback in each run)
            start_ram(TASKS[t], Path(self.learn_dir) / "game_state_ckpts")
        for r in self.rewards:
            if KINDS[r].model:
                _, cfg = load_model(self.align_models[r])
                if cfg["model"] != KINDS[r].model:
                    fail(f"align_models.{r}: {self.align_models[r]} is a {cfg['model']} run, not {KINDS[r].model}")
        return self

    def runs(self) -> list[TrainArgs]:
        common = {name: self.setting(name) for name in GRID_SETTINGS if name != "steps"}
        out = []
        cells = (fork_cells(self.forks, self.rewards) if self.forks else
                 [(task, reward, None) for task in self.tasks for reward in self.rewards])
        # seed by seed, so a grid stopped part-way holds whole seeds: every task and kind paired
        for seed in self.seeds:
            for task, reward, fork in cells:
                kind = KINDS[reward]
                own = {**common, "text": common["text"] if kind.language else None}
                if not kind.shapes:  # the grid's shaping form is for the kinds that shape
                    own.update({k: _RUN_DEFAULTS[k] for k in _FORM_SETTINGS})
                own.update({k: _RUN_DEFAULTS[k] for k in CONTRAST_SETTINGS if k not in kind.reads})  # models' alone
                words_of = self.instruction_tasks.get(task) if kind.language else None
                for k in (self.instructions if kind.language and own["text"] is None else [None]):
                    out.append(TrainArgs(task=task, out="", reward=reward, align_model=self.align_models.get(reward)
                                         if kind.model else None, instruction=k or 1, steps=self.steps,
                                         seed=seed, learn_dir=self.learn_dir, instruction_task=words_of, fork=fork,
                                         **own))
        return out

    def as_dict(self) -> dict:
        """The spec as its TOML reads, every setting filled in (what grid.json records)."""
        d = {k: v for k, v in asdict(self).items() if k != "settings"}
        d.update({name: self.setting(name) for name in GRID_SETTINGS if name != "steps"})
        for key in ("instruction_tasks", "recipe", "forks"):  # grids from before them keep their record
            if not d[key]:
                d.pop(key)
        return d

    def digest(self) -> str:
        from extlearn.align.checkpoint import model_digest

        d = {k: v for k, v in asdict(self).items() if k not in ("settings", "learn_dir", "recipe")}
        for key in ("instruction_tasks", "forks"):  # grids from before them keep their hash
            if not d[key]:
                d.pop(key)
        # the reward models by content (as run ids have them): a model rebuilt with other weights
        # makes another grid, and a packed grid moved to another checkout still resumes
        d["align_models"] = {k: model_digest(v) or v for k, v in self.align_models.items()}
        d.update({name: self.setting(name) for name in _ALWAYS_HASHED})
        d.update({k: v for k, v in self.settings.items() if k not in _ALWAYS_HASHED and v != _RUN_DEFAULTS[k]})
        d = as_hashed(d)  # today's names as grids were first hashed: the same grid
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


_RUN_DEFAULTS = {f.name: f.default for f in fields(TrainArgs)}
_FORM_SETTINGS = ("shaping", "milestone_threshold", "milestone_hold", "milestone_fpr", "shaping_obs", "death_cost")


def run_id(args: TrainArgs) -> str:
    return identity_run_id(args.identity())


def load_spec(path: str | Path) -> GridSpec:
    path = Path(path)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such grid spec (a TOML file; see extlearn/experiments/spec.py)")

    try:
        raw = tomllib.loads(read_bounded(path, MAX_JSON_BYTES, "a grid spec").decode("utf-8"))
    except UnicodeDecodeError:
        raise ExtlearnError(f"{path}: not UTF-8 text (a grid spec is TOML)") from None
    except RecursionError:
        raise ExtlearnError(f"{path}: TOML nested too deep (a grid spec)") from None
    except tomllib.TOMLDecodeError as e:
        raise ExtlearnError(f"{path}: not valid TOML ({e})") from None
    own = {f.name for f in fields(GridSpec)} - {"settings"}
    known = own | set(GRID_SETTINGS) | {"form"}  # form: phi_scale's old name (legacy_settings)
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ExtlearnError(f"{path}: unknown key(s) {', '.join(unknown)} (expected {', '.join(sorted(known))})")
    if "forks" in raw and not (isinstance(raw["forks"], list) and raw["forks"]):
        raise ExtlearnError(f"{path}: forks must be a non-empty list of fork ids ({', '.join(FORKS)})")
    if "forks" in raw:
        raw.setdefault("tasks", [])  # its forks' goals (GridSpec)
    missing = [k for k in ("tasks", "rewards", "seeds", "steps") if k not in raw]
    if missing:
        raise ExtlearnError(f"{path}: missing key(s) {', '.join(missing)}")
    models = raw.get("align_models", {})
    if not isinstance(models, dict) or not all(isinstance(v, str) and v for v in models.values()):
        raise ExtlearnError(f"{path}: align_models must be a table of reward kind = run folder (a string)")
    unknown = sorted(k for k in models if k not in KINDS or not KINDS[k].model)
    if unknown:
        raise ExtlearnError(f"{path}: align_models.{unknown[0]}: not a reward kind with a model (expected "
                            f"{', '.join(k for k in KINDS if KINDS[k].model)})")
    for key in ("learn_dir", "name", "recipe"):
        if key in raw and not isinstance(raw[key], str):
            raise ExtlearnError(f"{path}: {key} = {raw[key]!r}: expected a string")
    raw["instruction_tasks"] = _instruction_tasks(raw.get("instruction_tasks", {}), path)
    here = path.resolve().parent
    raw["align_models"] = {k: str((here / v).resolve()) for k, v in raw.get("align_models", {}).items()}
    learn_dir = raw.get("learn_dir") or os.environ.get("EXTLEARN_LEARN_DIR", "")
    raw["learn_dir"] = str((here / learn_dir).resolve()) if learn_dir else ""
    settings = legacy_settings({k: raw.pop(k) for k in list(raw) if k not in own}, str(path))
    if "recipe" in raw:
        _fill_from_recipe(raw, settings, path)
    return GridSpec(**raw, settings=settings).validate(str(path)).check_inputs(str(path))


def _fill_from_recipe(raw: dict, settings: dict, path: Path) -> None:
    """``recipe = "NAME"``: its settings where the spec gives none, and its model for its reward
    kind where ``align_models`` names none."""
    try:
        recipe = get_recipe(raw["recipe"])
    except ExtlearnError as e:
        raise ExtlearnError(f"{path}: {e}") from None
    rewards = raw["rewards"] if isinstance(raw["rewards"], list) else []
    if recipe.reward is not None and recipe.reward not in rewards:
        raise ExtlearnError(f"{path}: recipe {recipe.name} is for reward {recipe.reward}, which rewards does not "
                            f"hold ({rewards!r:.80})")
    filled = recipe.settings()
    model = filled.pop("align_model", None)
    if model is not None:
        raw["align_models"].setdefault(recipe.reward, model)
    for name, value in filled.items():
        settings.setdefault(name, value)


def _instruction_tasks(table, path: Path) -> dict[int, int]:
    """``[instruction_tasks]``: task = the other task whose instruction its language runs read."""
    if not isinstance(table, dict):
        raise ExtlearnError(f"{path}: instruction_tasks must be a table of task = another task")
    out = {}
    for key, other in table.items():
        if not re.fullmatch(r"[1-9][0-9]{0,3}", key) or isinstance(other, bool) or not isinstance(other, int):
            raise ExtlearnError(f"{path}: instruction_tasks.{key} = {other!r}: expected task id = another task id")
        if int(key) == other:
            raise ExtlearnError(f"{path}: instruction_tasks.{key} = {other}: its own task (a control reads "
                                "another's)")
        out[int(key)] = other
    return out
