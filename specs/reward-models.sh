#!/usr/bin/env bash
# The verification grid's two reward models (specs/verify-100k.toml's align_models), rebuilt
# from the public human demo. Training is deterministic for the same code, data and one torch
# thread on one machine (measured: two LEARN trainings on one build agree to every printed digit;
# another machine gave other digests: results/verify-100k/README.md), and a
# grid names its models by content (a hash of architecture, encoders and weights), so a
# rebuild that differs makes another grid instead of mixing into this one.
# The Ext-LEARN model that ships inside the package (extlearn/align/shipped/ext-learn) is the float16
# rounding of this script's runs13/agent-30k-nce as built on 2026-12-17 (sha256:f12c718ef41bc5c8); whether
# another machine rebuilds that digest is not yet known (its first rebuild did not give the pinned
# 8eab6906271e74c2 of 2026-12-16).
#   bash specs/reward-models.sh ../shared/data/atari-demo/MontezumaRevenge.demo ../exp
# About 55 minutes on 2 cores: default build 6 min, its agent features ~30 min, Ext-LEARN
# training 11 epochs ~20 min; the small build and LEARN's training ~3 min beside it.
set -euo pipefail
demo=${1:?usage: specs/reward-models.sh DEMO OUT_ROOT}
root=${2:?usage: specs/reward-models.sh DEMO OUT_ROOT}
x=${EXTLEARN:-extlearn}
export OMP_NUM_THREADS=1
mkdir -p "$root/runs" "$root/runs13"
# LEARN: action frequencies + sentence vector, same-room negatives, on the small build
( [ -f "$root/mr/dataset.json" ] || $x data build --demo "$demo" --explore-train 0 --out "$root/mr"
  $x align train --data "$root/mr" --model learn --scheme same-room --pairs-per-epoch 160000 \
    --out "$root/runs/learn-same-room" ) &
# Ext-LEARN: agent-centric frames, BCE + InfoNCE, on the default build
[ -f "$root/mr30k/dataset.json" ] || $x data build --demo "$demo" --out "$root/mr30k"
$x align features --data "$root/mr30k"
$x align train --data "$root/mr30k" --epochs 11 --out "$root/runs13/agent-30k-nce"
wait
${PYTHON:-python} - "$root" <<'PY'
import sys
from extlearn.align.checkpoint import model_digest
for run in ("runs/learn-same-room", "runs13/agent-30k-nce"):
    print(run, model_digest(f"{sys.argv[1]}/{run}"))
PY
