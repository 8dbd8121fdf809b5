"""The reward model that ships inside the package: the default Ext-LEARN alignment run, so that
``extlearn rl train --reward ext-learn`` and ``load_potential("ext-learn", None, ...)`` work right
after ``pip install``, with no 55-minute rebuild.

``ext-learn/`` is the run folder ``specs/reward-models.sh`` wrote on 2026-12-17 as
``runs13/agent-30k-nce`` (agent-centric EfficientNet-Lite0 crops, MiniLM text, BCE + InfoNCE, 11 epochs
on the 30k-clip data set; ``state.json`` keeps its per-epoch select-room figures), its weights stored
as float16 (1.7 MB of safetensors, under the repository's 2 MiB a file; they load into the float32
model). The float32 original is ``sha256:f12c718ef41bc5c8``, the model the 2026-12-17 tuning grids
(results/tune-forms/ext-learn-*) name; along 150 steps of tasks 4 and 8's stored solutions the two
give P(match) within 0.0002 of each other. The digest is pinned here and checked by ``tests/test_shaping.py``. It is not
the model the 2026-12-16 grids pinned (``sha256:8eab6906271e74c2``): that one could not be rebuilt on
a later machine (results/verify-100k/README.md), which is why one now ships.

``ext-learn-v3/`` ships beside it and is not a default: reward model 3's chosen run (results/align-v3,
``base``: the same recipe on the build with 2,000 select-room exploration clips; float32 original
``sha256:d901ca4563f9c668``), stored as float16 in the same way (each tensor of its ``best.safetensors``
saved ``.half()`` with ``safetensors.torch``; P(match) within 0.0006 of the original
along tasks 4 and 8's stored solutions). Its float32 original passed the tuning screen under the
``kept`` form (results/tune-forms/v3-*); the report-task verification of it (specs/verify-report-v3.toml)
names this copy, so that any clone can go on with it. A grid or run reads it only when it names this
folder.

Light on purpose (no torch): the run arguments resolve the default from here.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent

# reward kind -> (run folder, its model digest as extlearn.align.checkpoint.model_digest gives it)
SHIPPED = {"ext-learn": (_HERE / "ext-learn", "sha256:e2f8e26d4347de3a")}
# not a default: named by the grids that verify it
MODEL_3 = (_HERE / "ext-learn-v3", "sha256:a832df8a84f6af65")


def default_run(kind: str) -> str | None:
    """The run folder that ships for reward kind ``kind``; None where none does (only the default
    Ext-LEARN model ships; LEARN's, a baseline, is built with ``specs/reward-models.sh``)."""
    entry = SHIPPED.get(kind)
    return str(entry[0]) if entry is not None else None
