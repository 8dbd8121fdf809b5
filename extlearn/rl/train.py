"""One PPO run on one of LEARN's tasks, top to bottom.

``train(TrainArgs(...))`` checks everything it will need (task, reward kind, alignment run and
its encoders, instruction, shaping numbers) before any env is stepped, then trains SB3 PPO
with the language shaping wrapper, records every finished episode, checkpoints atomically
every ``checkpoint_every`` steps (and resumes from there when started again on the same
folder), and finally evaluates the policy for ``eval_steps`` steps without learning.

Run folder::

    config.json         the run's arguments (a different run in the same folder is refused)
    episodes.jsonl      one line per finished training episode: step (global step at its end),
                        success, length, env_return, language_return, lethal_touches (goal
                        touches by a player already falling to his death: no success)
    tb/                 TensorBoard logs (SB3's, plus extlearn/* curves)
    checkpoint/         policy.safetensors, optimizer.pt, state.json (steps, episodes)
    result.json         written last: totals, AUC, final-policy evaluation; a finished run
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import asdict, fields
from itertools import accumulate, pairwise
from pathlib import Path

import torch

from extlearn.common.archive import member_names, read_member
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import (
    MAX_JSON_BYTES,
    MAX_RECORDS_BYTES,
    atomic_path,
    atomic_write_text,
    check_output,
    check_record,
    claim_folder,
    damaged,
    exclusive,
    parse_json,
    read_bounded,
    read_json,
    regular_file,
)
from extlearn.game.env import make_env
from extlearn.game.tasks import get_task, learn_files, start_ram, task_instruction
from extlearn.kinds import KINDS, reward_kind
from extlearn.rl.args import TrainArgs, check_text, identity_run_id, legacy_settings
from extlearn.rl.metrics import auc
from extlearn.rl.presets import get_ppo_preset
from extlearn.shaping.capture import CaptureClipScreens
from extlearn.shaping.diagnose import play_threshold
from extlearn.shaping.potentials import load_potential
from extlearn.shaping.shaping import (
    AddShapingObservation,
    LanguageShaping,
    ShapingConfig,
    VecAddShapingObservation,
    VecLanguageShaping,
)

RESULT_VERSION = 1


def _atomic_json(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2))


# A packed run (``extlearn experiments pack``) is one member of its pack's ``runs.zip``,
# ``<id>.json``: its result.json with the run's ``args`` and its episode records (``records``: one
# list per field) folded in. One archive per pack, not a file per run: the results budget
# (tests/test_repository.py) counts 4 KiB disk blocks, and most runs are smaller than one. Every
# reader below takes the run's folder path (``runs/<id>``) and reads the packed run where there is
# no folder. Packs of 2026-12-17 to 2026-12-21 keep each run as one file, ``runs/<id>.json.gz``
# (the same JSON, gzipped); they are still read, and rewritten as an archive when packed again.
PACK_ARCHIVE = "runs.zip"
PACKED_SUFFIX = ".json.gz"
RUN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")  # a run id's letters; not ".." nor a path


def packed_path(folder: Path) -> Path:
    """Where a pack of 2026-12-17 to 2026-12-21 keeps the run of ``runs/<id>``: one file."""
    folder = Path(folder)
    if folder.name in ("", ".."):  # `--out .` (no name) or `..` (a name, but not the folder's own)
        folder = Path(os.path.abspath(folder))
    return folder.with_name(folder.name + PACKED_SUFFIX)


def archive_path(folder: Path) -> Path:
    """The archive that holds the packed run of ``runs/<id>``: ``runs.zip`` beside ``runs/``."""
    # absolute first: a one-part relative folder ("run") has "." for a parent, which has no name;
    # abspath, not Path.absolute: "..", as a folder, is its parent's own ("/a/b/.." is "/a")
    return Path(os.path.abspath(folder)).parent.parent / PACK_ARCHIVE


def member_name(folder: Path) -> str:
    return Path(folder).name + ".json"


def packed_names(grid_dir: Path) -> list[str]:
    """The run ids a grid folder or pack holds packed, in its archive or (older) as files."""
    grid_dir = Path(grid_dir)
    members = member_names(grid_dir / PACK_ARCHIVE, "a pack's runs")
    bad = next((m for m in members if not (m.endswith(".json") and RUN_NAME.fullmatch(m[:-5]))), None)
    if bad is not None:  # a name is a run id, never a path (runs/<id> is where it is read as)
        raise ExtlearnError(f"{grid_dir / PACK_ARCHIVE}: member {bad!r:.80}: expected a run id, <id>.json "
                            "(a damaged or foreign archive)")
    names = [m[:-5] for m in members]
    # a damaged one too (a link, a folder): refused when it is read
    return names + [p.name[:-len(PACKED_SUFFIX)] for p in (grid_dir / "runs").glob(f"*{PACKED_SUFFIX}")]


def has_result(folder: Path) -> bool:
    """Whether the run folder holds its result.json; one there that is not a regular file (a link
    to /dev/zero, a FIFO, a folder) is refused, never taken for an unfinished run and replaced."""
    return regular_file(Path(folder) / "result.json", MAX_JSON_BYTES, "a PPO run's result") is not None


def is_finished(folder: Path) -> bool:
    """A run folder with its result.json, or a packed run."""
    folder = Path(folder)
    return (has_result(folder) or packed_path(folder).is_file()
            or member_name(folder) in member_names(archive_path(folder), "a pack's runs"))


def _packed_bytes(folder: Path) -> tuple[bytes, str] | None:
    """The packed run stored for ``folder`` as JSON bytes, and where it is (for messages); None
    where the folder holds a result.json, or nothing is packed for it."""
    folder = Path(folder)
    if (folder / "result.json").is_file():
        return None
    old = packed_path(folder)
    if old.exists() or old.is_symlink():
        return read_bounded(old, MAX_RECORDS_BYTES, "a packed run"), str(old)
    archive = archive_path(folder)
    data = read_member(archive, member_name(folder), MAX_RECORDS_BYTES, "a pack's runs")
    return None if data is None else (data, f"{archive}: {member_name(folder)}")


def packed_where(folder: Path) -> str | None:
    """Where the packed run of ``folder`` is, as messages name it (None: not packed)."""
    found = _packed_bytes(folder)
    return None if found is None else found[1]


def _read_packed(folder: Path) -> tuple[dict, str] | None:
    """The packed run stored for ``folder`` and where it is (None where the folder holds a
    result.json, or no packed run is there)."""
    found = _packed_bytes(folder)
    if found is None:
        return None
    data, path = found
    run = check_record(parse_json(data, path, "a packed run"), path, version="int", identity="dict", args="dict",
                       records="dict")
    cols = run["records"]
    if not all(isinstance(v, list) for v in cols.values()) or len({len(v) for v in cols.values()}) > 1:
        raise ExtlearnError(f"{path}: records: expected one list per field, all of one length (a damaged file)")
    deltas = run.pop("deltas", [])  # packs of before 2026-12-21 store every field as it is
    if not isinstance(deltas, list) or not all(isinstance(k, str) and k in cols for k in deltas):
        raise ExtlearnError(f"{path}: deltas: expected a list of fields of its records (a damaged file)")
    for key in deltas:
        bad = next((n for n, d in enumerate(cols[key], 1) if type(d) is not int), None)
        if bad is not None:
            raise ExtlearnError(f"{path}: episode {bad}: {key} = {cols[key][bad - 1]!r:.60}: expected a whole number "
                                "(stored as the difference from the episode before; a damaged file)")
        cols[key] = list(accumulate(cols[key]))
    check_run_name(run["identity"], Path(folder).name, path)  # a member named for one run holds that run
    return run, path


def check_run_name(identity: dict, name: str, where) -> None:
    """A record found under ``name`` (a pack's member ``<name>.json``, a folder ``runs/<name>``) is
    that run: its identity gives the same id (``extlearn.rl.args.identity_run_id``; every run
    packed under results/ does). One named for another task, kind or seed would be counted there."""
    ident = check_record(identity, f"{where}: identity", task="int", reward="str", seed="int")
    if ident["reward"] not in KINDS:
        raise ExtlearnError(f"{where}: identity reward {ident['reward']!r}: expected one of {', '.join(KINDS)}")
    try:
        want = identity_run_id(ident)
    except (TypeError, ValueError):  # a field of the id of another type (instruction_task "x")
        raise ExtlearnError(f"{where}: identity: not a run's identity (a damaged or foreign record)") from None
    if want != name:
        raise ExtlearnError(f"{where}: its record is run {want!r:.120}, not {name!r:.80} (stored under another run's "
                            "name: a damaged or edited pack)")


def read_result(path: Path) -> dict:
    """A finished run's result.json (or a packed run's result, ``runs/<id>/result.json`` naming it),
    every figure a report reads checked (a file changed by hand is one line naming it, not a
    KeyError in a plot). A packed run's ``args`` and episodes are left out: they are its config
    (``read_config``) and records (``read_episodes``), not its result."""
    path = Path(path)
    packed = _read_packed(path.parent) if path.name == "result.json" else None
    if packed is not None:
        r, path = packed
        r.pop("records")
    else:
        r = read_json(path, "a PPO run's result")
    r = check_record(r, path, version="int", identity="dict", steps="int", episodes="int", successes="int",
                     auc="number")
    r.pop("args", None)
    if r["version"] != RESULT_VERSION:
        raise ExtlearnError(f"{path}: version {r['version']!r}; this extlearn reads version {RESULT_VERSION} "
                            "(written by another extlearn?)")
    if r.get("eval") is not None or r.get("final_successes") is not None:  # null: a run without a final evaluation
        check_record(r, path, final_successes="int", eval="dict")
    ident = check_record(r["identity"], f"{path}: identity", task="int", reward="str", seed="int")
    if ident["reward"] not in KINDS:
        raise ExtlearnError(f"{path}: identity reward {ident['reward']!r}: expected one of {', '.join(KINDS)}")
    for key in ("steps", "episodes", "successes", "auc", "final_successes"):
        if r.get(key) is not None and r[key] < 0:
            raise ExtlearnError(f"{path}: {key} = {r[key]!r}: expected a non-negative figure")
    return r


def read_config(folder: Path) -> dict:
    """A run's stored arguments, ``{"version", "identity", "args"}``: its config.json, or in a pack
    the ``args`` its result carries beside the same identity."""
    folder = Path(folder)
    packed = _read_packed(folder)
    if packed is not None:
        run = packed[0]
        return {"version": run["version"], "identity": run["identity"], "args": run["args"]}
    if (folder / "config.json").is_file() or not (folder / "result.json").is_file():
        path = folder / "config.json"
        return check_record(read_json(path, "a PPO run's config"), path, version="int", identity="dict", args="dict")
    path = folder / "result.json"  # a pack of before 2026-12-17: result.json (with args) and episodes.jsonl.gz
    r = check_record(read_json(path, "a PPO run's result"), path, version="int", identity="dict")
    if not isinstance(r.get("args"), dict):
        raise ExtlearnError(f"{path}: no config.json beside it, and no 'args' in it (expected a run folder or a "
                            "packed run)")
    return {"version": r["version"], "identity": r["identity"], "args": r["args"]}


def packed_run(folder: Path) -> bytes:
    """A finished run as a pack stores it (JSON, compressed by the archive): its result with the
    run's ``args`` (the identity is the same in config and result, so stored once) and its episode
    records as ``records``, one list per field, the fields named in ``deltas`` (``step``) as the
    difference from the episode before; the same run gives the same bytes."""
    folder = Path(folder)
    result = read_result(folder / "result.json")  # checked; packed figures come back the same
    config = read_config(folder)
    if (config["version"], config["identity"]) != (result["version"], result["identity"]):
        raise ExtlearnError(f"{folder}: its config and result name different runs (a damaged or edited record)")
    packed = _read_packed(folder)  # a packed run's name is checked as it is read
    if packed is None:
        check_run_name(result["identity"], folder.name, folder / "result.json")
    raw = packed[0] if packed is not None else read_json(folder / "result.json", "a PPO run's result")
    eps = finished_episodes(folder, result)
    fields_ = list(dict.fromkeys(k for e in eps for k in e))
    if any(set(e) != set(fields_) for e in eps):
        raise ExtlearnError(f"{folder}: episode records with different fields (a damaged or foreign file)")
    body = {k: v for k, v in raw.items() if k not in ("args", "deltas", "records")}
    records = {k: [e[k] for e in eps] for k in fields_}
    # The step at each episode's end climbs through the run; as differences it compresses far better
    # (the 330 runs committed by 2026-12-20: 3,360 KiB of disk blocks before, 2,760 after).
    deltas = ["step"] if "step" in records else []  # a run that ended no episode has no fields
    for key in deltas:
        records[key] = [b - a for a, b in pairwise([0, *records[key]])]
    body.update(args=config["args"], deltas=deltas, records=records)
    return json.dumps(body, separators=(",", ":")).encode()


def finished_episodes(folder: Path, result: dict) -> list[dict]:
    """A finished run's episode records, as many as its result counts (a file cut short, emptied
    or swapped would otherwise give curves of another length without a word)."""
    folder = Path(folder)
    eps = read_episodes(folder / "episodes.jsonl")
    if len(eps) != result["episodes"]:
        where = next((p for p in (folder / "episodes.jsonl", folder / "episodes.jsonl.gz") if p.exists()),
                     packed_where(folder) or folder / "episodes.jsonl")
        raise ExtlearnError(f"{where}: {len(eps)} episode records, but result.json counts "
                            f"{result['episodes']} (a damaged or foreign file)")
    return eps


def read_episodes(path: Path, limit: int | None = None) -> list[dict]:
    """A run's episode records: ``episodes.jsonl`` (or ``episodes.jsonl.gz`` beside it, an older
    pack), or a packed run's (``runs/<id>/episodes.jsonl`` naming them)."""
    path = Path(path)
    packed = path.with_name(path.name + ".gz")
    if not path.exists() and not path.is_symlink():
        if not packed.exists() and not packed.is_symlink():
            packed = _read_packed(path.parent)
            if packed is None:
                return []
            cols, where = packed[0]["records"], packed[1]
            out = [dict(zip(cols, row, strict=True)) for row in zip(*cols.values(), strict=True)]
            for n, rec in enumerate(out, 1):
                check_record(rec, f"{where}: episode {n}", step="int", success="bool")
            return out if limit is None else out[:limit]
        path = packed
    try:
        text = read_bounded(path, MAX_RECORDS_BYTES, "episode records").decode("utf-8")
    except UnicodeDecodeError as e:
        raise ExtlearnError(f"{path}: unreadable episode records ({e})") from None
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                rec = json.loads(line)
            except (ValueError, RecursionError):  # a line cut by a kill: everything before it is intact
                break
            if not isinstance(rec, dict):
                raise ExtlearnError(f"{path}:{n}: not an episode record")
            check_record(rec, f"{path}:{n}", step="int", success="bool")
            out.append(rec)
    return out if limit is None else out[:limit]


class Prepared:
    """Everything checked and loaded before the first env step. The potential is batched over
    ``n_envs`` environments (default: the PPO preset's)."""

    def __init__(self, args: TrainArgs, n_envs: int | None = None):
        kind = reward_kind(args.reward)
        args.check()
        self.task = get_task(args.task)
        for name in ("steps", "eval_steps", "checkpoint_every"):
            if int(getattr(args, name)) < (1 if name != "eval_steps" else 0):
                raise ExtlearnError(f"{name} must be a positive integer, not {getattr(args, name)!r}")
        self.ppo = get_ppo_preset(args.preset)
        ShapingConfig(lam=args.lam, gamma=self.ppo.gamma, shaping=args.shaping, fade=args.lam_fade,
                      milestone_threshold=args.milestone_threshold, milestone_hold=args.milestone_hold,
                      death_cost=args.death_cost)  # checked early
        learn_dir = Path(args.learn_dir) if args.learn_dir else None
        if learn_dir is None or not learn_dir.is_dir():
            raise ExtlearnError(f"learn_dir {args.learn_dir or '(not given)'}: expected LEARN's data folder "
                                "(game_state_ckpts/ and test_lang_data.pkl)")

        self.ckpt_dir, instructions = learn_files(learn_dir)
        start_ram(self.task, self.ckpt_dir)  # the start state exists and is the task's
        self.instruction = None

        if check_text(args.text, args.reward) is not None:
            self.instruction = args.text.strip()
        elif kind.language:
            words_of = get_task(args.instruction_task) if args.instruction_task is not None else self.task
            self.instruction = task_instruction(instructions, words_of, args.instruction)
        def potential(n):
            return load_potential(args.reward, args.align_model, self.instruction or "", n, args.form,
                                  floor=args.phi_floor, full_window=args.full_window, seed=args.seed,
                                  smooth=args.phi_smooth, task=self.task.id, ckpt_dir=self.ckpt_dir,
                                  runtime=args.model_runtime)

        self.make_potential, self.shaping_obs = potential, args.shaping_obs
        self.potential = potential(n_envs or self.ppo.n_envs)
        # a play-calibrated milestone: the threshold from random play with this run's own potential
        # (deterministic for the run's seed, so a resumed or re-run run gets the same one)
        self.milestone_threshold = args.milestone_threshold
        if args.shaping == "milestone" and args.milestone_fpr and kind.shapes:
            self.milestone_threshold = play_threshold(make_env(self.task.id, self.ckpt_dir, self.ppo.env_preset),
                                                      potential(1), args.milestone_fpr, seed=args.seed)
        self.shaping = ShapingConfig(lam=args.lam, gamma=self.ppo.gamma, shaping=args.shaping, fade=args.lam_fade,
                                     milestone_threshold=self.milestone_threshold, milestone_hold=args.milestone_hold,
                                     death_cost=args.death_cost)

    def make_venv(self, seed: int):
        from stable_baselines3.common.vec_env import DummyVecEnv

        def factory():
            env = make_env(self.task.id, self.ckpt_dir, self.ppo.env_preset)
            return CaptureClipScreens(env) if self.potential.needs_screens else env

        venv = DummyVecEnv([factory] * self.ppo.n_envs)
        venv.seed(seed)
        venv = VecLanguageShaping(venv, self.potential, self.shaping)
        return VecAddShapingObservation(venv) if self.shaping_obs else venv

    def policy(self) -> tuple[str, dict]:
        """SB3's policy and its arguments. With the shaping state observed: the same network (Nature
        CNN to 512 features, linear heads) with the state beside its features."""
        if not self.shaping_obs:
            return "CnnPolicy", {}
        return "MultiInputPolicy", {"features_extractor_kwargs": {"cnn_output_dim": 512}, "net_arch": []}


def _make_callback(out: Path, n_done_episodes: int, every: int, save):
    from stable_baselines3.common.callbacks import BaseCallback

    class RecordAndCheckpoint(BaseCallback):
        """Appends finished episodes to episodes.jsonl; checkpoints between rollouts (after
        an update, so weights, optimizer and step count agree)."""

        def _on_training_start(self):
            self.file = open(out / "episodes.jsonl", "a")  # noqa: SIM115 (open for the whole training; closed at its end)
            self.episodes = n_done_episodes
            self.last_ckpt = self.num_timesteps

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if not done:
                    continue
                ep = info["episode_returns"]
                rec = {"step": int(self.num_timesteps), "success": bool(ep["success"]), "length": ep["length"],
                       "env_return": ep["env"], "language_return": round(ep["language"], 6),
                       "lethal_touches": ep["lethal_touches"]}
                self.file.write(json.dumps(rec) + "\n")
                self.episodes += 1
                self.logger.record_mean("extlearn/success", float(rec["success"]))
                self.logger.record_mean("extlearn/language_return", rec["language_return"])
                self.logger.record_mean("extlearn/episode_length", rec["length"])
            return True

        def _on_rollout_start(self):  # after each update: a diverged policy is never checkpointed or trained on
            if not all(torch.isfinite(p).all() for p in self.model.policy.parameters()):
                raise ExtlearnError(f"{out}: PPO diverged (non-finite weights after the update before step "
                                    f"{self.num_timesteps:,}); its last good checkpoint is kept (lower the learning "
                                    "rate or --lam)")
            if self.num_timesteps - self.last_ckpt >= every:
                self.checkpoint()

        def checkpoint(self):
            self.file.flush()
            os.fsync(self.file.fileno())
            save(self.model, self.episodes)
            self.last_ckpt = self.num_timesteps

        def _on_training_end(self):
            self.checkpoint()
            self.file.close()

    return RecordAndCheckpoint()


def _save_checkpoint(folder: Path, model, episodes: int) -> None:
    from safetensors.torch import save_model

    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "policy.safetensors") as tmp:
        save_model(model.policy, str(tmp))  # handles the policy's shared feature-extractor tensors
    with atomic_path(folder / "optimizer.pt") as tmp:
        torch.save(model.policy.optimizer.state_dict(), tmp)
    # Written last: it names the step count the two files above belong to.
    _atomic_json(folder / "state.json", {"steps": int(model.num_timesteps), "episodes": int(episodes)})


def _load_checkpoint(folder: Path, model, max_steps: int) -> dict:
    """The checkpoint into ``model``; a damaged one (written atomically, so damaged from outside:
    a state missing beside its weights, unreadable, or claiming more steps than the run's budget
    and one rollout) is a one-line error that says how to start the run again; nothing is
    overwritten."""
    from safetensors.torch import load_model

    try:
        state = read_json(folder / "state.json", "a PPO checkpoint's state")
        check_record(state, folder / "state.json", steps="int", episodes="int")
        steps, episodes = state["steps"], state["episodes"]
        if steps < 0 or episodes < 0:
            raise ValueError(f"steps {steps}, episodes {episodes}: negative")
        if steps > max_steps:
            raise ValueError(f"{steps:,} steps, beyond this run's budget ({max_steps:,} with its last rollout)")
        load_model(model.policy, str(folder / "policy.safetensors"))
        model.policy.optimizer.load_state_dict(torch.load(folder / "optimizer.pt", weights_only=True))
    except Exception as e:  # safetensors, pickle, shape and key errors alike: the files are not ours as written
        raise damaged(folder, e, "delete that folder to train this run again from step 0") from None
    model.num_timesteps = steps  # SB3's own update counter (a log figure) restarts from 0
    return {"steps": steps, "episodes": episodes}


def evaluate(model, prepared: Prepared, steps: int, seed: int) -> dict:
    """The policy, sampling its actions, for ``steps`` agent steps in the unshaped task (a policy that
    observes the shaping state is shown it; the shaped reward is not counted)."""
    env = make_env(prepared.task.id, prepared.ckpt_dir, prepared.ppo.env_preset)
    if prepared.shaping_obs:
        env = AddShapingObservation(LanguageShaping(env, prepared.make_potential(1), prepared.shaping))
    obs, _ = env.reset(seed=seed)
    episodes = successes = 0
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=False)
        obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            episodes += 1
            successes += bool(info["success"])
            obs, _ = env.reset()
    env.close()
    return {"steps": steps, "episodes": episodes, "successes": successes}


def train(args: TrainArgs, progress: bool = True) -> dict:
    """Train (or resume, or return the result of a finished run in ``args.out``); one process
    at a time per run folder."""
    out = check_output(args.out, "out", folder=True)
    identity = args.identity()
    if (out / "config.json").is_file() or has_result(out):
        old = read_config(out)
        if old["identity"] != identity:
            raise ExtlearnError(f"{out}: holds a different run ({old.get('identity')}); choose another folder")
        if has_result(out):
            return read_result(out / "result.json")
    prepared = Prepared(args)  # all checks before any training
    claim_folder(out, "a PPO run", ours=lambda d: (d / "config.json").is_file(), leftovers=(".lock", "error.txt"))
    with exclusive(out / ".lock", str(out)):
        return _train(args, prepared, out, identity, progress)


def _train(args: TrainArgs, prepared: Prepared, out: Path, identity: dict, progress: bool) -> dict:
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    p = prepared.ppo
    venv = prepared.make_venv(args.seed)
    policy, policy_kwargs = prepared.policy()
    model = PPO(policy, venv, policy_kwargs=policy_kwargs or None, learning_rate=p.learning_rate,
                n_steps=p.n_steps, batch_size=p.batch_size,
                n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
                ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, seed=args.seed,
                normalize_advantage=args.normalize_advantage,
                tensorboard_log=str(out / "tb"), device="cpu", verbose=0)
    ckpt = out / "checkpoint"
    episodes = 0
    if ckpt.exists() and not ckpt.is_dir():
        raise damaged(ckpt, NotADirectoryError("not a folder"), "delete it to train this run again from step 0")
    # any checkpoint file there means a checkpoint: one without its state is refused, not retrained over
    found = ckpt.is_dir() and any(f.name in ("state.json", "policy.safetensors", "optimizer.pt")
                                  for f in ckpt.iterdir())
    state = _load_checkpoint(ckpt, model, args.steps + p.n_steps * p.n_envs) if found else None
    if state:
        episodes = state["episodes"]
        kept = read_episodes(out / "episodes.jsonl", episodes)  # drop episodes after the checkpoint
        if len(kept) < episodes:
            raise ExtlearnError(f"{out / 'episodes.jsonl'}: {len(kept)} episode records, but the checkpoint counts "
                                f"{episodes}; delete {ckpt} to train this run again from step 0")
    # written once the checkpoint has loaded (a run refused on resume is left as it was), and
    # before anything else (a folder with our files but no config would be refused as foreign)
    _atomic_json(out / "config.json", {"version": RESULT_VERSION, "identity": identity, "args": asdict(args)})
    if state:
        (out / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in kept))
        venv.shaper.successes = sum(bool(e["success"]) for e in kept)  # where lam_fade has got to
        if progress:
            print(f"resuming {out} at step {model.num_timesteps:,} ({episodes} episodes)")
    else:
        (out / "episodes.jsonl").write_text("")
    start_steps, t0 = model.num_timesteps, time.time()
    remaining = max(0, args.steps - model.num_timesteps)
    callback = _make_callback(out, episodes, args.checkpoint_every, lambda m, n: _save_checkpoint(ckpt, m, n))
    if remaining:
        model.learn(remaining, callback=callback, reset_num_timesteps=False, tb_log_name="ppo", progress_bar=progress)
    wall = time.time() - t0
    venv.close()
    eps = read_episodes(out / "episodes.jsonl")
    ev = evaluate(model, prepared, args.eval_steps, args.seed + 1_000_003) if args.eval_steps else None
    result = {
        "version": RESULT_VERSION,
        "identity": identity,
        "steps": int(model.num_timesteps),
        "episodes": len(eps),
        "successes": int(sum(e["success"] for e in eps)),
        "auc": auc([e["step"] for e in eps], [e["success"] for e in eps], args.steps),
        "final_successes": ev["successes"] if ev else None,
        "eval": ev,
        "instruction_text": prepared.instruction,
        "train_wall_s": round(wall, 1),
        # frames encoded by the image features (each by all their encoders) since this process started
        "image_encodings": int(getattr(prepared.potential, "encoded", 0)),
        "sps": round((model.num_timesteps - start_steps) / wall, 1) if wall > 0 and remaining else None,
    }
    if args.milestone_fpr:  # the threshold the run set on play (older runs' results keep their keys)
        result["milestone_threshold_from_play"] = prepared.milestone_threshold
    _atomic_json(out / "result.json", result)
    return result


def args_from_dict(d: dict) -> TrainArgs:
    d = legacy_settings(d, "run arguments")
    known = {f.name for f in fields(TrainArgs)}
    unknown = set(d) - known
    if unknown:
        raise ExtlearnError(f"unknown run argument(s): {', '.join(sorted(unknown))}")
    return TrainArgs(**d)
