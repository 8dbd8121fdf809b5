#!/usr/bin/env bash
# Reward model 3 (issue 24, item 4): which calibration map, committed before its first run
# (2026-12-20, 17:13 UTC). Disclosed: the temperature's test-room ECE was read once already
# (results/align-v3/eval/base-calibrated.json: 0.094 -> 0.095); that read is why a second map
# exists. The choice between the two is made here on the select rooms only.
#
#   bash specs/align-v3-calibration.sh OUT_ROOT LEARN_DIR RESULTS     (OUT_ROOT: align-v3.sh's)
#
# 1. A copy of align-v3's chosen run (base) gets an isotonic map fit on the same fresh
#    select-room pairs the temperature was fit on (`align calibrate --method isotonic`) ->
#    runs/base-isotonic. The temperature's copy is align-v3-read.sh's runs/base-calibrated.
# 2. Both copies are judged on the select rooms (`align eval --select-only`, the judged draws,
#    not the fit draws; no phi-on-play: a monotone map keeps its rank statistics).
# Rule: the map with the lower select same-room ECE is chosen, and becomes `align calibrate`'s
# default --method. Only the chosen copy is then read on the test rooms, once
#    (`align eval RUN --learn-dir D --json`, as align-v3-read.sh read the temperature's copy) ->
#    RESULTS/eval/<copy>.json, unless that read exists already (the temperature's does), and the
#    copy's calibration.json goes to RESULTS/runs/<copy>/.
# Nothing ships from this: the shipped model stays uncalibrated until a tuning screen asks for it.
set -euo pipefail
root=${1:?usage: specs/align-v3-calibration.sh OUT_ROOT LEARN_DIR RESULTS}
learn=${2:?usage: specs/align-v3-calibration.sh OUT_ROOT LEARN_DIR RESULTS}
results=${3:?usage: specs/align-v3-calibration.sh OUT_ROOT LEARN_DIR RESULTS}
x=${EXTLEARN:-extlearn}
export OMP_NUM_THREADS=1
ev="$root/eval-calibration"
mkdir -p "$ev" "$results/eval"
iso="$root/runs/base-isotonic"
if [ ! -f "$iso/calibration.json" ]; then
  rm -rf "$iso" && mkdir -p "$iso"
  cp "$root/runs/base/"{config.json,state.json,best.safetensors} "$iso/"
  $x align calibrate "$iso" --method isotonic > "$ev/base-isotonic.calibration.json"
fi
for name in base-calibrated base-isotonic; do
  [ -s "$ev/$name.select.json" ] || $x align eval "$root/runs/$name" --select-only --json > "$ev/$name.select.json"
done
chosen=$(${PYTHON:-python} - "$ev" <<'PY'
import json
import sys
from pathlib import Path

ece = {}
for name in ("base-calibrated", "base-isotonic"):
    r = json.loads((Path(sys.argv[1]) / f"{name}.select.json").read_text())
    ece[name] = r["select"]["ece_same_room"]
    print(name, "select same-room ECE", round(ece[name], 4), file=sys.stderr)
print(min(ece, key=ece.get))
PY
)
echo "chosen: $chosen"
[ -s "$results/eval/$chosen.json" ] ||
  $x align eval "$root/runs/$chosen" --learn-dir "$learn" --json > "$results/eval/$chosen.json"
mkdir -p "$results/runs/base-isotonic"
cp "$iso/calibration.json" "$results/runs/base-isotonic/"
mkdir -p "$results/eval-calibration" && cp "$ev"/*.json "$results/eval-calibration/"
