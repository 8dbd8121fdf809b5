#!/usr/bin/env bash
# Reward model 3 (issue 24), second comparison, committed before its first run (2026-12-20,
# 17:03 UTC): the two training options built after specs/align-v3.sh was committed, against the
# same base, on the same build, under the same rule.
#
#   bash specs/align-v3b.sh OUT_ROOT [LEARN_DIR]     (OUT_ROOT: align-v3.sh's, holding mr30k-sel
#                                                      and runs/base; both are reused, not rebuilt)
# Candidates, seed 0, the default recipe otherwise (11 epochs, best epoch by select same-room):
#   span        --span-pairs 0.25        (a quarter of each epoch's pairs show 1-7 consecutive clips
#                                         as 15 frames spread over them; the potential then reads
#                                         the episode's last 45 s, not the last 2.5 s)
#   altered     --altered-negatives 0.1  (a tenth of the pairs' negatives: the anchor's own clip with
#                                         one described event changed in one word)
# The shuffled-frames control of align-v3.sh, stopped there after 4 of 11 epochs, is resumed from
# its last epoch (align train resumes a run folder that holds it) to its 11 epochs. It is not a
# candidate: its best select same-room against base's answers "shuffled frames clearly below
# ordered ones (>= 0.05)".
#
# Rule, the same as align-v3.sh's: each run (base included, re-read by this commit's code so that
# all three are read alike) is judged with `align eval RUN --select-only --phi-on-play --json`. A
# candidate is eligible if its select same-room accuracy is at least base's - 0.02. Its score is the
# mean over tasks 4 and 8 of the pooled Spearman(phi, progress). The eligible candidate with the
# highest score is chosen if it beats base's by at least 0.05; otherwise base stays. A chosen
# candidate is read once on the test rooms and all 15 tasks (as specs/align-v3-read.sh step 1,
# into results/align-v3/eval/) and, by align-v3-read.sh's shipping rule, would ship beside the
# default, not as it. If base stays, nothing more is read on the test rooms.
#
# Cost, from align-v3: each training ~30-35 min of one core (two at a time), each select-only
# evaluation ~3 min, the control's 7 epochs ~20 min.
set -euo pipefail
root=${1:?usage: specs/align-v3b.sh OUT_ROOT [LEARN_DIR]}
learn=${2:-../shared/data/learn}
x=${EXTLEARN:-extlearn}
export OMP_NUM_THREADS=1
data="$root/mr30k-sel"
ev="$root/eval-v3b"
mkdir -p "$ev"
[ -f "$data/dataset.json" ] && [ -f "$root/runs/base/best.safetensors" ] ||
  { echo "specs/align-v3b.sh: $root lacks align-v3.sh's build or its base run" >&2; exit 2; }
judge() {  # name
  [ -s "$ev/$1.select.json" ] ||
    $x align eval "$root/runs/$1" --select-only --learn-dir "$learn" --phi-on-play --json > "$ev/$1.select.json"
}
train() {  # name, then the run's options
  local name=$1
  shift
  $x align train --data "$data" --epochs 11 --out "$root/runs/$name" "$@"
  judge "$name"
}
(train span --span-pairs 0.25; judge base) &
(train altered --altered-negatives 0.1; train shuffled --shuffle-frames) &
wait
${PYTHON:-python} - "$ev" <<'PY'
import json
import sys
from pathlib import Path

rows = {}
for f in sorted(Path(sys.argv[1]).glob("*.select.json")):
    r = json.loads(f.read_text())
    tuning = r["phi_on_play"]["all"]["per_task"]
    rows[f.name.split(".")[0]] = {
        "select_same_room": r["select"]["accuracy_same_room"],
        "order_accuracy": r["select"]["order_accuracy"],
        "order_accuracy_shuffled_frames": r["select"]["order_accuracy_shuffled_frames"],
        "altered_accuracy": r["select"].get("altered_accuracy"),
        "tuning_spearman": sum(t["spearman"] or 0.0 for t in tuning) / len(tuning),
        "tuning_auroc_near_far": sum(t["auroc_near_far"] or 0.5 for t in tuning) / len(tuning),
    }
for name, r in rows.items():
    print(name, json.dumps(r))
base = rows["base"]
eligible = {n: r for n, r in rows.items() if n not in ("base", "shuffled")
            and r["select_same_room"] >= base["select_same_room"] - 0.02}
best = max(eligible, key=lambda n: eligible[n]["tuning_spearman"], default=None)
chosen = best if best and eligible[best]["tuning_spearman"] >= base["tuning_spearman"] + 0.05 else "base"
print("chosen:", chosen)
PY
