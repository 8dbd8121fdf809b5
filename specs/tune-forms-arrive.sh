#!/usr/bin/env bash
# The arrive-form screen (issue 43), committed before its first run (2026-12-24): the RAM oracle
# (oracle-progress) under the shaping forms arrive and kept at lambda in {0.3, 1, 3}, tasks 4 and 8
# (the tuning tasks) x seeds 0-2 x 50k steps, preset fast; ExtOnly's runs are results/tune-50k/base's.
# kept at lambda 1 is results/tune-forms/kept (specs/tune-forms-kept.toml, run 2026-12-17).
#
# The rule, fixed now (no run of these grids has been made):
# 1. An arm's score is the geometric mean over tasks 4 and 8 of oracle-progress's per-task AUC
#    ratio to ExtOnly (mean AUC over seeds 0-2 / ExtOnly's), as `python bench/tuning_table.py
#    GRIDS --base results/tune-50k/base` prints it; the paired AUC ratio [95% Fieller] is
#    reported beside it, never used to choose.
# 2. arrive's lambda is the one of {0.3, 1, 3} with the highest score. kept's best is the highest
#    of kept at {0.3, 1 (2.107, results/tune-forms/kept), 3}.
# 2b. Added 2026-12-24 after the three arrive arms were read (0.3: 1.001, 1: 0.994, 3: 1.300), before
#    any other run: a best lambda at the grid's edge extends the grid by one arm at lambda 10
#    (specs/tune-forms-arrive-lam10.toml), which joins rule 2 as a fourth lambda. kept gets the same:
#    if its best of 0.3 / 1 / 3 is at 3, specs/tune-forms-kept-lam10.toml runs and joins it.
# 3. "arrive beats kept on the screen" iff arrive's best score is above kept's best score.
# 4. Control: random phi (reward `random`) under arrive at the chosen lambda, same tasks, seeds and
#    steps (specs/tune-forms-arrive-random.toml, written with that lambda and committed before its
#    first run). The oracle's pass counts only if the control scores below 1.
# 5. Hard tasks (whether the bank-and-die loop is gone): the oracle under arrive at the chosen
#    lambda on tasks 1, 2 and 14 x seeds 0-2 x 100k (specs/verify-hard-arrive.toml, committed before
#    its first run), read beside results/verify-hard's kept (lambda 1) runs of the same tasks and
#    seeds: runs that ever succeed (first_success), mean episode length, the share of episodes
#    ending in a lost life and the share ending at the time limit (bench/episode_ends.py).
# 6. If arrive beats kept, the report-task verification (oracle and reward model 3 under arrive,
#    40 runs each, and the hard tasks with both) gets its own spec, committed before its first run.
#    If it does not, no report-task run of arrive is made and the results README says so.
# 7. specs/tune-forms-arrive-lam1-cost01.toml (arrive with death_cost 0.1) is optional: run last,
#    if the compute allows; it enters rule 2 as a fourth arrive arm only if all six runs finished.
#
# Order (compute: 2 cores): arrive at 1, 0.3, 3 (then 10, rule 2b); kept at 0.3, 3; the random
# control; the hard tasks; the death cost. Each grid resumes where it stopped; each is packed as it
# completes. Run it from a worktree of a commit, so that no edit in progress reaches a run:
#   git worktree add ../wt HEAD && cd ../wt
#   EXTLEARN=/path/to/extlearn-wrapper RESULTS=/path/to/main/results bash specs/tune-forms-arrive.sh SPEC...
# (the wrapper runs `python -m extlearn` of the venv with the worktree as its current folder; RESULTS:
# where packs are written and read, the main checkout's results/).
#   bash specs/tune-forms-arrive.sh specs/tune-forms-arrive-lam1.toml [SPEC ...]
set -euo pipefail
cd "$(dirname "$0")/.."
exp=${EXP:-../exp}
bin=${EXTLEARN:-.venv/bin/extlearn}
res=${RESULTS:-results}
for spec in "$@"; do
  name=$(basename "$spec" .toml)
  case $name in
    verify-hard-*) reuse=("$res/verify-hard"); dest=$res/$name ;;
    verify-report-*) reuse=("$res/verify-report/oracle" "$res/verify-100k"); dest=$res/verify-report/${name#verify-report-} ;;
    *) reuse=("$res/tune-50k/base"); dest=$res/tune-forms/${name#tune-forms-} ;;
  esac
  "$bin" experiments run "$spec" --out "$exp/$name" --workers 2 "${reuse[@]/#/--reuse=}" --no-report
  "$bin" experiments pack "$exp/$name" --out "$dest" "${reuse[@]/#/--share=}"
done
