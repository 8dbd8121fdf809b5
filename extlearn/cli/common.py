"""What the command groups share: the options a command line gave, where LEARN's files are, task ids,
one torch thread."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.game.solutions import SOLUTIONS_DIR
from extlearn.game.tasks import TASKS, get_task, learn_files, load_instructions

GIVEN = "_options_given"  # the values each one-value option was given on this command line (extlearn.cli's parser)


def given_options(ns: argparse.Namespace) -> set[str]:
    """The options (their dests) that took a value on this command line, not their defaults."""
    return set(getattr(ns, GIVEN, {}))


LEARN_DIR_ENV = "EXTLEARN_LEARN_DIR"
MAX_WORKERS = 256  # --workers: processes started at once (a million would fork until the kernel stops)


def args_learn_dir(args) -> Path:
    """LEARN's data folder: holds ``game_state_ckpts/`` and ``test_lang_data.pkl``."""
    value = args.learn_dir or os.environ.get(LEARN_DIR_ENV)
    if not value:
        raise ExtlearnError(
            f"--learn-dir not given: pass the folder holding LEARN's game_state_ckpts/ and "
            f"test_lang_data.pkl (or set {LEARN_DIR_ENV})"
        )
    path = Path(value)
    if not path.is_dir():
        raise ExtlearnError(f"--learn-dir {path}: not a directory")
    return path


def args_ckpt_dir(args) -> Path:
    return Path(args.ckpt_dir) if args.ckpt_dir else learn_files(args_learn_dir(args))[0]


def args_instructions(args) -> dict[int, list[str]]:
    path = Path(args.instructions) if args.instructions else learn_files(args_learn_dir(args))[1]
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such instruction file (LEARN's test_lang_data.pkl)")
    return load_instructions(path)


def args_solutions_dir(args) -> Path:
    return Path(args.solutions) if args.solutions else SOLUTIONS_DIR


def args_task_ids(values: list[str] | None) -> list[int]:
    ids = [get_task(v).id for v in values] if values else list(TASKS)
    twice = sorted({t for t in ids if ids.count(t) > 1})
    if twice:
        raise ExtlearnError(f"--task {' '.join(map(str, values))}: task {twice[0]} given twice")
    return ids



def one_thread() -> None:
    import torch

    torch.set_num_threads(1)  # measured: more threads on a busy 2-core box collapse throughput


def add_learn_args(q, instructions: bool = False) -> None:
    q.add_argument("--learn-dir",
                   help=f"folder with LEARN's game_state_ckpts/ and test_lang_data.pkl (env {LEARN_DIR_ENV})")
    q.add_argument("--ckpt-dir", help="start-state folder, if not <learn-dir>/game_state_ckpts")
    if instructions:
        q.add_argument("--instructions", help="LEARN's test_lang_data.pkl, if not in <learn-dir>")
