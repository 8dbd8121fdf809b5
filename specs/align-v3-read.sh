#!/usr/bin/env bash
# Reward model 3 (issue 24), the read after specs/align-v3.sh has chosen: committed before the
# choice was known (2026-12-20, while align-v3.sh was still building its data set).
#
#   bash specs/align-v3-read.sh OUT_ROOT CHOSEN LEARN_DIR RESULTS
#
# 1. The chosen run, on the test rooms and all 15 tasks, once: the pre-registered read
#    (`align eval RUN --learn-dir D --phi-on-play --json`) -> RESULTS/eval/CHOSEN.json.
# 2. Calibration (added after align-v3.sh was committed, before any run of it was read; it makes
#    no choice): a copy of the chosen run gets a temperature fit on fresh select-room pairs
#    (`align calibrate`), so the chosen run's own digest is untouched; the copy is read on the test
#    rooms without the phi-on-play rollouts (the temperature keeps every ranking, so retrieval,
#    AUROC and the rank statistics of phi on play are the uncalibrated run's) ->
#    RESULTS/eval/CHOSEN-calibrated.json. Test ECE is read from here.
# 3. What every candidate left, packed without weights: config.json, state.json (per-epoch select
#    figures), calibration.json where there is one, and the select-only evaluations.
#
# What ships, fixed here before any candidate finished (2026-12-20, 14:20 UTC; amended 14:37, still
# before any candidate finished or was evaluated): if align-v3.sh's rule chooses a candidate other
# than base, that run (uncalibrated, as its rule judged it) ships beside the default as
# extlearn/align/shipped/ext-learn-v3/ (float16 weights, digest pinned in a test), so that a later
# session can screen it on the tuning tasks without rebuilding it. It does not become the default
# yet: every grid spec that names no model reads the default, and would change its runs; the
# default changes when a tuning screen shows the new model pays. If the rule chooses base, nothing
# ships (the shipped model is the same recipe on the build without the select-room clips).
# Neither waits for the test-room read, which cannot change it.
set -euo pipefail
root=${1:?usage: specs/align-v3-read.sh OUT_ROOT CHOSEN LEARN_DIR RESULTS}
chosen=${2:?usage: specs/align-v3-read.sh OUT_ROOT CHOSEN LEARN_DIR RESULTS}
learn=${3:?usage: specs/align-v3-read.sh OUT_ROOT CHOSEN LEARN_DIR RESULTS}
results=${4:?usage: specs/align-v3-read.sh OUT_ROOT CHOSEN LEARN_DIR RESULTS}
x=${EXTLEARN:-extlearn}
export OMP_NUM_THREADS=1
run="$root/runs/$chosen"
cal="$root/runs/$chosen-calibrated"
mkdir -p "$results/eval" "$results/runs"
[ -s "$results/eval/$chosen.json" ] ||
  $x align eval "$run" --learn-dir "$learn" --phi-on-play --json > "$results/eval/$chosen.json"
if [ ! -f "$cal/calibration.json" ]; then
  rm -rf "$cal" && mkdir -p "$cal"
  cp "$run/config.json" "$run/state.json" "$run/best.safetensors" "$cal/"
  $x align calibrate "$cal" --method temperature > /dev/null  # (the default when this ran; isotonic since)
fi
[ -s "$results/eval/$chosen-calibrated.json" ] ||
  $x align eval "$cal" --learn-dir "$learn" --json > "$results/eval/$chosen-calibrated.json"
for r in "$root"/runs/*/; do
  name=$(basename "$r")
  mkdir -p "$results/runs/$name"
  for f in config.json state.json calibration.json; do
    if [ -f "$r/$f" ]; then cp "$r/$f" "$results/runs/$name/"; fi
  done
done
cp "$root"/eval/*.select.json "$results/eval/"
