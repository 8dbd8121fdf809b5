"""One PPO run on one of LEARN's tasks, top to bottom.

``train(TrainArgs(...))`` checks everything it will need (task, reward kind, alignment run and
its encoders, instruction, shaping numbers) before any env is stepped, then trains SB3 PPO
with the language shaping wrapper, records every finished episode, checkpoints atomically
every ``checkpoint_every`` steps (and resumes from there when started again on the same
folder), and finally evaluates the policy for ``eval_steps`` steps without learning.

A fork run (``fork``, :mod:`extlearn.game.forks`) trains in the fork's env, told its ``task``: its
episode records carry ``goal`` (the task whose goal was reached, or null) and its final-policy
evaluation ``successes_by_goal``; a single-goal run's records are as they always were.

It writes the run's records into its folder (config.json, episodes.jsonl, result.json last: their
format and readers are :mod:`extlearn.rl.records`), and beside them::

    tb/                 TensorBoard logs (SB3's, plus extlearn/* curves)
    checkpoint/         policy.safetensors, optimizer.pt, state.json (steps, episodes)
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import torch

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import (
    atomic_path,
    atomic_write_text,
    check_output,
    check_record,
    claim_folder,
    damaged,
    exclusive,
    read_json,
)
from extlearn.game.env import make_env
from extlearn.game.forks import get_fork
from extlearn.game.tasks import get_task, learn_files, start_ram, task_instruction
from extlearn.kinds import reward_kind
from extlearn.rl.args import TrainArgs, check_text
from extlearn.rl.metrics import auc
from extlearn.rl.presets import get_ppo_preset
from extlearn.rl.records import RESULT_VERSION, has_result, read_config, read_episodes, read_result
from extlearn.shaping.capture import CaptureClipScreens
from extlearn.shaping.diagnose import play_threshold
from extlearn.shaping.potentials import load_potential
from extlearn.shaping.shaping import (
    AddShapingObservation,
    LanguageShaping,
    VecAddShapingObservation,
    VecLanguageShaping,
)


def _atomic_json(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2))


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
        self.shaping = args.shaping_config(self.ppo.gamma)  # checked once, before anything loads
        learn_dir = Path(args.learn_dir) if args.learn_dir else None
        if learn_dir is None or not learn_dir.is_dir():
            raise ExtlearnError(f"learn_dir {args.learn_dir or '(not given)'}: expected LEARN's data folder "
                                "(game_state_ckpts/ and test_lang_data.pkl)")

        self.ckpt_dir, instructions = learn_files(learn_dir)
        start_ram(self.task, self.ckpt_dir)  # the start state exists and is the task's
        self.fork = args.fork  # checked by args.check(): a fork whose goals hold the task
        self.instruction = None

        if check_text(args.text, args.reward) is not None:
            self.instruction = args.text.strip()
        elif kind.language:
            words_of = get_task(args.instruction_task) if args.instruction_task is not None else self.task
            self.instruction = task_instruction(instructions, words_of, args.instruction)
        def potential(n):
            return load_potential(args.reward, args.align_model, self.instruction or "", n, args.phi_scale,
                                  floor=args.phi_floor, full_window=args.full_window, seed=args.seed,
                                  smooth=args.phi_smooth, task=self.task.id, ckpt_dir=self.ckpt_dir,
                                  runtime=args.model_runtime, contrast=args.phi_contrast,
                                  contrast_k=args.contrast_k, baseline_text=args.baseline_text)

        self.make_potential, self.shaping_obs = potential, args.shaping_obs
        self.potential = potential(n_envs or self.ppo.n_envs)
        # a play-calibrated milestone: the threshold from random play with this run's own potential
        # (deterministic for the run's seed, so a resumed or re-run run gets the same one)
        if args.shaping == "milestone" and args.milestone_fpr and kind.shapes:
            threshold = play_threshold(self.env(), potential(1), args.milestone_fpr, seed=args.seed)
            self.shaping = replace(self.shaping, milestone_threshold=threshold)
        self.milestone_threshold = self.shaping.milestone_threshold

    def env(self):
        """One env of the run's task (a fork run's: the fork's, ending at either goal), unshaped."""
        return make_env(self.task.id, self.ckpt_dir, self.ppo.env_preset, fork=self.fork)

    def make_venv(self, seed: int):
        from stable_baselines3.common.vec_env import DummyVecEnv

        def factory():
            env = self.env()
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


def _make_callback(out: Path, n_done_episodes: int, every: int, save, fork: bool = False):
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
                if fork:  # the goal reached (a task id), or null
                    rec["goal"] = info.get("goal")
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
    env = prepared.env()
    if prepared.shaping_obs:
        env = AddShapingObservation(LanguageShaping(env, prepared.make_potential(1), prepared.shaping))
    obs, _ = env.reset(seed=seed)
    episodes = successes = 0
    by_goal = None if prepared.fork is None else {str(g): 0 for g in get_fork(prepared.fork).goals}
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=False)
        obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            episodes += 1
            successes += bool(info["success"])
            if by_goal is not None and info["goal"] is not None:
                by_goal[str(info["goal"])] += 1
            obs, _ = env.reset()
    env.close()
    out = {"steps": steps, "episodes": episodes, "successes": successes}
    return out if by_goal is None else {**out, "successes_by_goal": by_goal}


def train(args: TrainArgs, progress: bool = True, announce: str | None = None) -> dict:
    """Train (or resume, or return the result of a finished run in ``args.out``); one process
    at a time per run folder. ``announce`` (the command line's recipe line) goes to stderr once
    every check has passed and a checkpoint to resume from has loaded, before the first step."""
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
        return _train(args, prepared, out, identity, progress, announce)


def _train(args: TrainArgs, prepared: Prepared, out: Path, identity: dict, progress: bool,
           announce: str | None) -> dict:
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
    if announce:  # every check passed, the checkpoint (if any) read: what runs is said once
        print(announce, file=sys.stderr)
    if state:
        (out / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in kept))
        venv.shaper.successes = sum(bool(e["success"]) for e in kept)  # where lam_fade has got to
        if progress:
            print(f"resuming {out} at step {model.num_timesteps:,} ({episodes} episodes)")
    else:
        (out / "episodes.jsonl").write_text("")
    start_steps, t0 = model.num_timesteps, time.time()
    remaining = max(0, args.steps - model.num_timesteps)
    callback = _make_callback(out, episodes, args.checkpoint_every, lambda m, n: _save_checkpoint(ckpt, m, n),
                              fork=args.fork is not None)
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
    if args.phi_contrast != "none":  # the texts phi was taken against (older runs' results keep their keys)
        result["contrast_texts"] = prepared.potential.contrast_texts[1:]
    if args.milestone_fpr:  # the threshold the run set on play (older runs' results keep their keys)
        result["milestone_threshold_from_play"] = prepared.milestone_threshold
    if args.fork is not None:  # training's successes at each goal (the records' goal, counted)
        goals = get_fork(args.fork).goals
        result["successes_by_goal"] = {str(g): sum(e.get("goal") == g for e in eps) for g in goals}
    _atomic_json(out / "result.json", result)
    return result
