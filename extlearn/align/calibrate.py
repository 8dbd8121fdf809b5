"""``extlearn align calibrate``: temperature scaling of a trained run's P(match), fit on the
select rooms.

A model trained with BCE beside a contrastive term is rarely calibrated: the shipped model's
P(match) is off by 0.08 on average (ECE, results/align-calibration). Shaping forms that read φ
as a probability (``potential``, ``kept``, ``ratchet``) feel that; the milestone form (a
quantile) does not. One number fixes the common case, a model over- or under-confident
everywhere: P(match) = sigmoid(logit / T), T chosen to minimise the log loss of select-room
pairs (Guo et al. 2017). It keeps every ranking, so accuracy at 0.5 may move but AUROC,
retrieval and the milestone threshold's false-positive rate do not.

The pairs it is fit on are the select rooms' (never the test rooms'), drawn afresh under both
negative schemes with seeds of their own, not the judged draws' (:data:`FIT_SEED`): the select
figures ``align eval`` prints stay on pairs the fit has not seen, though they share the
select rooms' clips. The test rooms' ECE is the honest measure.

The temperature is written to ``calibration.json`` in the run folder with the digest of the
weights it was fit to; from then on every reader of the run (eval, score, shaping) gets the
calibrated model, and the run's digest, so every RL run that names it, changes with it
(:func:`extlearn.align.checkpoint.model_digest`). Delete the file to go back.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import expit

from extlearn.align.checkpoint import CALIBRATION_FILE, load_model, model_digest, read_config
from extlearn.align.metrics import calibration, pair_logits
from extlearn.align.run import AlignmentRun
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import atomic_write_text, read_json
from extlearn.data.pairs import PairSampler

FIT_SEED = {"same-room": 20_101, "trajectory": 20_102}  # not metrics.DRAW_SEED: the judged draws
LOG_T_BOUNDS = (-3.0, 3.0)  # T in [0.05, 20]


def _nll(logits: np.ndarray, labels: np.ndarray, t: float) -> float:
    z = logits / t
    return float(np.mean(np.logaddexp(0.0, z) - labels * z))  # -log sigmoid(z) for 1, -log(1 - sigmoid(z)) for 0


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """The T in [0.05, 20] minimising the mean log loss of sigmoid(logits / T) (convex in 1/T)."""
    logits, labels = np.asarray(logits, dtype=np.float64), np.asarray(labels, dtype=np.float64)
    res = minimize_scalar(lambda u: _nll(logits, labels, float(np.exp(u))), bounds=LOG_T_BOUNDS, method="bounded",
                          options={"xatol": 1e-5})
    return float(np.exp(res.x))


def calibrate(run_dir: str | Path, data: str | Path | None = None, pairs: int | None = None) -> dict:
    """Fits and writes the run's temperature; returns what ``calibration.json`` holds."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    state_path = run_dir / "state.json"
    if not state_path.is_file() or read_json(state_path, "an alignment run's state").get("done") is not True:
        raise ExtlearnError(f"{run_dir}: not a finished run (its best weights may still change); finish "
                            "`extlearn align train` first")
    model, _ = load_model(run_dir, calibrated=False)
    run = AlignmentRun(run_dir, cfg, model)
    tc = run.train_config
    ds, inp = run.training_inputs(data)
    n = pairs or tc.eval_pairs
    logits, labels = [], []
    for scheme, seed in FIT_SEED.items():
        draw = PairSampler(ds, "select", scheme).sample(n, seed=seed)
        logits.append(pair_logits(model, cfg["model"], inp, draw, shuffle_frames=tc.shuffle_frames))
        labels.append(draw.label.astype(np.float64))
    z, y = np.concatenate(logits).astype(np.float64), np.concatenate(labels)
    t = fit_temperature(z, y)
    record = {
        "version": 1,
        "temperature": t,
        "fit_to": model_digest(run_dir, calibrated=False),
        "fit_on": {"split": "select", "schemes": list(FIT_SEED), "seeds": list(FIT_SEED.values()), "pairs": len(y)},
        "select_log_loss": {"before": _nll(z, y, 1.0), "after": _nll(z, y, t)},
        "select_ece": {"before": calibration(expit(z), y)[0], "after": calibration(expit(z / t), y)[0]},
    }
    atomic_write_text(run_dir / CALIBRATION_FILE, json.dumps(record, indent=2) + "\n")
    record["digest"] = model_digest(run_dir)
    return record
