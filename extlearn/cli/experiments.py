"""`extlearn experiments …`: grids of PPO runs: run (local pool or Ray), report."""

from __future__ import annotations

import json

from extlearn.cli.common import MAX_WORKERS
from extlearn.common.errors import ExtlearnError
from extlearn.experiments.pack import pack_grid
from extlearn.experiments.report import finite, write_report
from extlearn.experiments.rerun import rerun
from extlearn.experiments.runner import run_grid
from extlearn.experiments.spec import load_spec
from extlearn.experiments.stats import summarize


def cmd_experiments_run(args) -> int:
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ExtlearnError(f"--workers {args.workers}: expected 1..{MAX_WORKERS} parallel runs")
    spec = load_spec(args.spec)
    counts = run_grid(spec, args.out, backend=args.backend, workers=args.workers, address=args.address,
                      reuse=tuple(args.reuse))
    reused = f", {counts['reused']} copied from {', '.join(args.reuse)}" if args.reuse else ""
    print(f"{args.out}: {counts['done']}/{counts['total']} runs done, {counts['failed']} failed "
          f"(ran {counts['ran']} this time{reused})")
    if not args.no_report and counts["done"]:
        print(f"report: {write_report(args.out)}")
    return 1 if counts["failed"] else 0


def cmd_experiments_report(args) -> int:
    path = write_report(args.out)
    if args.json:
        print(json.dumps(finite(summarize(args.out)), allow_nan=False))
    else:
        print(f"report: {path}")
    return 0


def cmd_experiments_pack(args) -> int:
    r = pack_grid(args.grid, args.out, tuple(args.share or ()))
    print(f"{args.out}: {r['packed']} finished runs packed ({r['unfinished']} unfinished left out), "
          f"{r['bytes'] / 1e6:.2f} MB with the report")
    return 0


def cmd_experiments_rerun(args) -> int:
    r = rerun(args.grid, args.run, args.out, learn_dir=args.learn_dir, align_model=args.align_model)
    if r["differences"]:
        print(f"{args.run}: NOT reproduced ({len(r['differences'])} difference(s)):")
        for d in r["differences"]:
            print(f"  {d}")
        return 1
    print(f"{args.run}: reproduced: result.json (wall time and steps/s aside) and all {r['episodes']} episode "
          f"records are the same; the re-run is in {args.out}")
    return 0


def add_commands(sub) -> None:
    ex = sub.add_parser("experiments", help="grids of PPO runs: run (local pool or Ray), report")
    esub = ex.add_subparsers(dest="command", required=True)
    q = esub.add_parser("run", help="run every run of a grid spec not yet finished, then write the report")
    q.add_argument("spec", help="grid spec (TOML; see extlearn/experiments/spec.py)")
    q.add_argument("--out", required=True, help="grid folder (resumed if it holds this grid)")
    q.add_argument("--backend", default="local", help="local (process pool, default) or ray")
    q.add_argument("--workers", type=int, help=f"parallel runs, 1..{MAX_WORKERS} (default: all cores; one torch thread "
                                               "each)")
    q.add_argument("--address", help="Ray cluster address (e.g. 10.0.0.1:6379 or 'auto'); default: a local Ray")
    q.add_argument("--reuse", action="append", default=[], metavar="GRID",
                   help="another grid folder or pack whose finished runs with the same ids are copied, not run "
                        "again (repeatable)")
    q.add_argument("--no-report", action="store_true")
    q.set_defaults(func=cmd_experiments_run)
    q = esub.add_parser("report", help="statistics, plots and report.html from a grid's stored results")
    q.add_argument("out", help="grid folder")
    q.add_argument("--json", action="store_true", help="print the summary as one JSON object (last line)")
    q.set_defaults(func=cmd_experiments_report)
    q = esub.add_parser("pack", help="a grid's results to commit: results (with their arguments), gzipped "
                                     "episodes, the report")
    q.add_argument("grid", help="grid folder")
    q.add_argument("--out", required=True, help="folder to write (e.g. results/NAME)")
    q.add_argument("--share", action="append", metavar="PACK",
                   help="a committed pack whose identical runs are listed in shared.json, not stored twice "
                        "(repeatable)")
    q.set_defaults(func=cmd_experiments_pack)
    q = esub.add_parser("rerun", help="train one finished run again from its record and compare the results")
    q.add_argument("grid", help="grid folder or pack (e.g. results/verify-100k)")
    q.add_argument("run", help="run id (a folder name under GRID/runs)")
    q.add_argument("--out", required=True, help="a new folder for the re-run")
    q.add_argument("--learn-dir", help="LEARN's task files, where the record's path does not hold them")
    q.add_argument("--align-model", help="the run's reward model, where the record's path does not hold it "
                                         "(it must be the same model: the run's identity names it by content)")
    q.set_defaults(func=cmd_experiments_rerun)
