"""`extlearn demo`: the whole pipeline, small."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from extlearn.cli.common import LEARN_DIR_ENV, args_learn_dir, one_thread
from extlearn.common.config import add_arguments, from_namespace
from extlearn.experiments.demo import DemoConfig, run_demo
from extlearn.experiments.stats import summarize


def cmd_demo(args) -> int:
    one_thread()

    cfg = from_namespace(DemoConfig, args)
    run_demo(args.demo, args_learn_dir(args), args.out, cfg, log=lambda m: print(m, file=sys.stderr, flush=True))
    print(json.dumps(summarize(Path(args.out) / "grid")))
    return 0


def add_commands(sub) -> None:
    q = sub.add_parser("demo", help="the whole pipeline, small: data set, alignment models, a PPO grid, the report")
    q.add_argument("--demo", required=True, help="the atari-demo MontezumaRevenge.demo file")
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.add_argument("--out", required=True, help="output folder (resumed if interrupted)")

    add_arguments(q, DemoConfig)
    q.set_defaults(func=cmd_demo)
