"""One reward kind's runs in one pack against a kind's runs in another, paired by task and seed
(as `extlearn experiments report` pairs two kinds of one grid): the measure of a control grid
that differs from another in one setting, e.g. Ext-LEARN with its own task's words against
Ext-LEARN reading another task's (specs/verify-report-v3-wrongwords.toml).

    python bench/paired_packs.py results/verify-report/v3:ext-learn results/verify-report/v3-wrongwords:ext-learn

The first is measured against the second: ratio of mean success AUC with its 95% interval,
the paired difference, pairs ahead / level / behind, the final policies' ratio, and each
task's means.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.cli import Parser  # noqa: E402
from extlearn.experiments.stats import load_runs, paired  # noqa: E402


def side(text: str) -> tuple[Path, str]:
    pack, sep, kind = text.rpartition(":")
    if not sep or not pack or not kind:
        raise argparse.ArgumentTypeError(f"{text!r}: expected PACK:KIND, e.g. results/verify-report/v3:ext-learn")
    return Path(pack), kind


def runs_of(pack: Path, kind: str, label: str) -> list[dict]:
    from extlearn.common.errors import ExtlearnError

    try:
        _, runs = load_runs(pack)
    except ExtlearnError as e:
        sys.exit(f"error: {e}")
    mine = [{**r, "reward": label} for r in runs if r["reward"] == kind]
    if not mine:
        sys.exit(f"error: {pack}: no runs of {kind} (it holds {', '.join(sorted({r['reward'] for r in runs}))})")
    return mine


def _ci(ci, unbounded) -> str:
    return "[{:.2f}, {:.2f}]".format(*ci) if ci else "[unbounded]" if unbounded else "[no interval]"


def main() -> None:
    ap = Parser(prog="paired_packs.py", description=__doc__.splitlines()[0])
    ap.add_argument("this", type=side, help="PACK:KIND measured ...")
    ap.add_argument("against", type=side, help="... against PACK:KIND")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    this, against = runs_of(*a.this, "this"), runs_of(*a.against, "against")
    if {r["folder"].name for r in this} & {r["folder"].name for r in against}:  # a run shared by two packs
        sys.exit("error: the same runs on both sides (the same run ids)")
    runs = this + against
    p = paired(runs, "this", "against")
    if not p["pairs"]:
        sys.exit("error: no task and seed that both sides ran")
    both = {(r["task"], r["seed"]) for r in this} & {(r["task"], r["seed"]) for r in against}
    paired_runs = [r for r in runs if (r["task"], r["seed"]) in both and r["final_successes"] is not None]
    per_task = {str(t): {s: sum(r["auc"] for r in rs) / len(rs) if (rs := [r for r in paired_runs if r["task"] == t
                                                                           and r["reward"] == s]) else None
                         for s in ("this", "against")} for t in sorted({t for t, _ in both})}
    out = {"this": f"{a.this[0]}:{a.this[1]}", "against": f"{a.against[0]}:{a.against[1]}", **p,
           "per_task_auc": per_task}
    if a.json:
        print(json.dumps(out, indent=1))
        return
    ahead = p["auc_pairs_ahead"]
    print(f"{out['this']} against {out['against']}: {p['pairs']} pairs on {p['tasks']} tasks")
    print(f"  AUC ratio {p['auc_ratio']:.2f} {_ci(p['ci'], p['ci_unbounded'])}, difference "
          f"{p['auc_diff']['mean']:+.1f} {_ci(p['auc_diff']['ci'], False)}, ahead / level / behind "
          f"{ahead['ahead']} / {ahead['level']} / {ahead['behind']}")
    if p.get("final_successes_ratio") is not None:
        print(f"  final successes ratio {p['final_successes_ratio']:.2f} "
              f"{_ci(p['final_successes_ci'], p['final_successes_ci_unbounded'])}")
    for t, v in per_task.items():
        print(f"  task {t}: AUC {v['this'] if v['this'] is None else round(v['this'], 1)} against "
              f"{v['against'] if v['against'] is None else round(v['against'], 1)}")


if __name__ == "__main__":
    main()
