"""``extlearn align calibrate``: a monotone map of a trained run's logit that makes its P(match)
calibrated, fit on the select rooms: one temperature, or an isotonic map.

A model trained with BCE beside a contrastive term is rarely calibrated: the shipped model's
P(match) is off by 0.08 on average (ECE, results/align-calibration). Shaping forms that read φ
as a probability (``potential``, ``kept``, ``ratchet``) feel that; the milestone form (a
quantile) does not. One number fixes the common case, a model over- or under-confident
everywhere: P(match) = sigmoid(logit / T), T chosen to minimise the log loss of select-room
pairs (Guo et al. 2017). It keeps every ranking, so accuracy at 0.5 may move but AUROC,
retrieval and the milestone threshold's false-positive rate do not.

One temperature cannot bend a reliability curve that is wrong in two directions. Reward model
3's chosen run (results/align-v3) is sure of its negatives and wrong about a tenth of them
(P(match) 0.01 where 10% of pairs are true) and slightly over-confident at the top; the best T
(2.18) trades one error for the other and leaves ECE where it was. ``method="isotonic"`` fits
the shape instead (Zadrozny & Elkan 2002): the fit pairs cut at equal-count quantiles of their
logit (:data:`ISOTONIC_BINS`), each bin's share of true pairs made non-decreasing by pooling
adjacent violators, one knot per pooled block (its mean logit, the logit of its share); the
logit is mapped through the increasing piecewise-linear function of those knots
(:class:`extlearn.align.checkpoint.MonotoneLogit`), strictly increasing everywhere, so it
too keeps every ranking.

The pairs it is fit on are the select rooms' (never the test rooms'), drawn afresh under both
negative schemes with seeds of their own, not the judged draws' (:data:`FIT_SEED`): the select
figures ``align eval`` prints stay on pairs the fit has not seen, though they share the
select rooms' clips. The test rooms' ECE is the honest measure.

The map is written to ``calibration.json`` in the run folder with the digest of the
weights it was fit to; from then on every reader of the run (eval, score, shaping) gets the
calibrated model, and the run's digest, so every RL run that names it, changes with it
(:func:`extlearn.align.checkpoint.model_digest`). Delete the file to go back.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import isotonic_regression, minimize_scalar
from scipy.special import expit

from extlearn.align.checkpoint import CALIBRATION_FILE, MonotoneLogit, load_model, model_digest, read_config
from extlearn.align.config import CALIBRATION_METHODS, MAX_CALIBRATION_PAIRS
from extlearn.align.metrics import calibration, pair_logits
from extlearn.align.run import AlignmentRun
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import MAX_JSON_BYTES, atomic_write_text, check_output, read_json, regular_file
from extlearn.data.pairs import PairSampler

FIT_SEED = {"same-room": 20_101, "trajectory": 20_102}  # not metrics.DRAW_SEED: the judged draws
LOG_T_BOUNDS = (-3.0, 3.0)  # T in [0.05, 20]
ISOTONIC_BINS = 25  # equal-count bins of the fit pairs' logits: 3,200 pairs each at the default 2 x 40,000
PROB_CLIP = 1e-4  # a bin with no true (or no false) pair maps to a finite logit


def _nll(logits: np.ndarray, labels: np.ndarray, t: float) -> float:
    z = logits / t
    return float(np.mean(np.logaddexp(0.0, z) - labels * z))  # -log sigmoid(z) for 1, -log(1 - sigmoid(z)) for 0


def _log_loss(p: np.ndarray, labels: np.ndarray) -> float:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return float(-np.mean(labels * np.log(p) + (1 - labels) * np.log1p(-p)))


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """The T in [0.05, 20] minimising the mean log loss of sigmoid(logits / T) (convex in 1/T)."""
    logits, labels = np.asarray(logits, dtype=np.float64), np.asarray(labels, dtype=np.float64)
    res = minimize_scalar(lambda u: _nll(logits, labels, float(np.exp(u))), bounds=LOG_T_BOUNDS, method="bounded",
                          options={"xatol": 1e-5})
    return float(np.exp(res.x))


def fit_isotonic(logits: np.ndarray, labels: np.ndarray, bins: int = ISOTONIC_BINS) -> tuple[list, list]:
    """Knots and values (both strictly increasing, in logit units) of the isotonic map: see the
    module's docstring."""
    z, y = np.asarray(logits, dtype=np.float64), np.asarray(labels, dtype=np.float64)
    order = np.argsort(z, kind="stable")
    z, y = z[order], y[order]
    cuts = np.array_split(np.arange(len(z)), min(bins, len(z)))
    mean_z = np.array([z[c].mean() for c in cuts])
    rate = np.array([y[c].mean() for c in cuts])
    weight = np.array([len(c) for c in cuts], dtype=np.float64)
    fit = isotonic_regression(rate, weights=weight, increasing=True)
    knots, values = [], []
    for a, b in zip(fit.blocks[:-1], fit.blocks[1:], strict=True):  # a knot per pooled block: mean logit, share
        w = weight[a:b]
        p = float(np.clip(np.sum(rate[a:b] * w) / w.sum(), PROB_CLIP, 1 - PROB_CLIP))
        knot, value = float(np.sum(mean_z[a:b] * w) / w.sum()), float(np.log(p / (1 - p)))
        if knots and (value <= values[-1] or knot <= knots[-1]):  # equal after clipping, or tied logits
            continue
        knots.append(knot)
        values.append(value)
    if len(knots) < 2:
        raise ExtlearnError("the fit pairs' true share does not rise with the logit: the model ranks no better than "
                            "chance on the select rooms, so there is nothing to calibrate")
    return knots, values


def _probs(z: np.ndarray, method: str, fit) -> np.ndarray:
    if method == "temperature":
        return expit(z / fit)
    with torch.no_grad():
        return expit(MonotoneLogit(*fit)(torch.from_numpy(z).float()).double().numpy())


def calibrate(run_dir: str | Path, data: str | Path | None = None, pairs: int | None = None,
              method: str = "isotonic") -> dict:
    """Fits and writes the run's calibration; returns what ``calibration.json`` holds."""
    if method not in CALIBRATION_METHODS:
        raise ExtlearnError(f"--method {method!r}: expected one of {', '.join(CALIBRATION_METHODS)}")
    if pairs is not None and (isinstance(pairs, bool) or not isinstance(pairs, int)
                              or not 100 <= pairs <= MAX_CALIBRATION_PAIRS):  # drawn at once: bounded
        raise ExtlearnError(f"{pairs!r}: expected 100..{MAX_CALIBRATION_PAIRS:,} pairs per negative scheme",
                            setting="pairs")
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    state_path = run_dir / "state.json"
    if (regular_file(state_path, MAX_JSON_BYTES, "an alignment run's state") is None
            or read_json(state_path, "an alignment run's state").get("done") is not True):
        raise ExtlearnError(f"{run_dir}: not a finished run (its best weights may still change); finish "
                            "`extlearn align train` first")
    check_output(run_dir / CALIBRATION_FILE, "run")  # writable, before the fit (not a temp file's error after it)
    regular_file(run_dir / CALIBRATION_FILE, MAX_JSON_BYTES, "a run's calibration")  # a link or FIFO: never replaced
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
    if method == "temperature":
        fit = fit_temperature(z, y)
        params = {"temperature": fit}
    else:
        fit = fit_isotonic(z, y)
        params = {"knots": fit[0], "values": fit[1]}
    p_before, p_after = expit(z), _probs(z, method, fit)
    record = {
        "version": 1,
        "method": method,
        **params,
        "fit_to": model_digest(run_dir, calibrated=False),
        "fit_on": {"split": "select", "schemes": list(FIT_SEED), "seeds": list(FIT_SEED.values()), "pairs": len(y)},
        "select_log_loss": {"before": _log_loss(p_before, y), "after": _log_loss(p_after, y)},
        "select_ece": {"before": calibration(p_before, y)[0], "after": calibration(p_after, y)[0]},
    }
    atomic_write_text(run_dir / CALIBRATION_FILE, json.dumps(record, indent=2) + "\n")
    record["digest"] = model_digest(run_dir)
    return record
