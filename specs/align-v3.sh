#!/usr/bin/env bash
# Reward model 3 (issue 24), committed before its first run: which of the new training options
# makes phi track progress, chosen on the select rooms and the tuning tasks only.
#
# Data: the default build plus 2,000 exploration clips wholly in the select rooms
# (--explore-select), so that select-room figures rest on more than the demo's 274 clips. The
# test rooms get none. Every candidate trains on this one build, seed 0, the default recipe
# (agent-centric frames, BCE + InfoNCE, 11 epochs, best epoch by select same-room accuracy):
#   base        the default recipe (the shipped model's, on the new build)
#   progress    --progress-pairs 0.25        (a quarter of each epoch: progress targets)
#   reordered   --reordered-negatives 0.1    (a fifth of the negatives: the events in another order)
#   both        --progress-pairs 0.25 --reordered-negatives 0.1
#   shuffled    --shuffle-frames             (the control: frames in random order)
#
# Rule, fixed here: each run is judged with `align eval RUN --select-only --phi-on-play` (select
# rooms; phi on the tuning tasks 4 and 8, epsilon 0 / 0.3 / 1, 3 rollouts, 300 steps: the
# defaults). A candidate is eligible if its select same-room accuracy is at least base's - 0.02.
# Its score is the mean over tasks 4 and 8 of the pooled Spearman(phi, progress). The eligible
# candidate with the highest score is chosen if it beats base's by at least 0.05; otherwise base
# (the simpler) stays. The shuffled control is not a candidate: its select same-room accuracy
# against base's answers "shuffled frames score clearly below ordered ones (>= 0.05)", and
# order_accuracy against order_accuracy_shuffled_frames says whether the model reads order.
# Only the chosen run is then read on the test rooms and all 15 tasks, once:
#   extlearn align eval RUN --learn-dir ../shared/data/learn --phi-on-play --json  -> results/align-v3/
#
#   bash specs/align-v3.sh ../shared/data/atari-demo/MontezumaRevenge.demo ../exp/align-v3
# Cost, estimated from specs/reward-models.sh: build ~7 min, agent features ~35 min on 2 cores,
# each training ~20 min of one core (two at a time), each select-only evaluation ~3 min.
set -euo pipefail
demo=${1:?usage: specs/align-v3.sh DEMO OUT_ROOT [LEARN_DIR]}
root=${2:?usage: specs/align-v3.sh DEMO OUT_ROOT [LEARN_DIR]}
learn=${3:-$(dirname "$demo")/../learn}
x=${EXTLEARN:-extlearn}
export OMP_NUM_THREADS=1
mkdir -p "$root/runs" "$root/eval"
[ -f "$root/mr30k-sel/dataset.json" ] || $x data build --demo "$demo" --explore-select 2000 --out "$root/mr30k-sel"
$x align features --data "$root/mr30k-sel"
train() {  # name, then the run's options
  local name=$1
  shift
  $x align train --data "$root/mr30k-sel" --epochs 11 --out "$root/runs/$name" "$@"
  $x align eval "$root/runs/$name" --select-only --learn-dir "$learn" --phi-on-play --json \
    > "$root/eval/$name.select.json"
}
(train base; train reordered --reordered-negatives 0.1; train shuffled --shuffle-frames) &
(train progress --progress-pairs 0.25; train both --progress-pairs 0.25 --reordered-negatives 0.1) &
wait
${PYTHON:-python} - "$root" <<'PY'
import json
import sys
from pathlib import Path

root = Path(sys.argv[1])
rows = {}
for f in sorted((root / "eval").glob("*.select.json")):
    r = json.loads(f.read_text())
    tuning = r["phi_on_play"]["all"]["per_task"]
    rows[f.name.split(".")[0]] = {
        "select_same_room": r["select"]["accuracy_same_room"],
        "order_accuracy": r["select"]["order_accuracy"],
        "order_accuracy_shuffled_frames": r["select"]["order_accuracy_shuffled_frames"],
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
