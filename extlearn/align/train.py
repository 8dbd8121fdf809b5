"""``extlearn align train``: AdamW on sampled training-room pairs, judged each epoch on the
select rooms (never the test rooms), best checkpoint kept by select-room same-room accuracy,
early stopping, TensorBoard logs, resumable after a kill."""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from dataclasses import fields as dc_fields
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from extlearn.align.checkpoint import build_model, read_config, run_config, save_weights
from extlearn.align.config import LOSSES, SCHEMES, TrainConfig
from extlearn.align.features import Inputs, batch_inputs
from extlearn.align.metrics import judge, judged_draws
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import (
    MAX_JSON_BYTES,
    atomic_path,
    atomic_write_text,
    check_output,
    claim_folder,
    damaged,
    exclusive,
    read_json,
    regular_file,
)
from extlearn.data.counterfactual import counterfactual_descriptions
from extlearn.data.pairs import SCHEMES as PAIR_SCHEMES
from extlearn.data.pairs import Pairs, PairSampler
from extlearn.data.store import load_dataset
from extlearn.encoders.cache import more_text_features
from extlearn.models import MODELS, FramesAndTokens

assert set(SCHEMES) == set(PAIR_SCHEMES) and {loss for k in MODELS.values() for loss in k.losses} == set(LOSSES)

MAX_LOSS = 100.0  # an epoch's mean training loss above it: the model diverged
_NOT_LOGGED = ("pairs", "milestone_threshold", "milestone_fpr")  # per epoch: pair counts and shaping figures


def contrastive_loss(model, inp: Inputs, pairs, idx: np.ndarray, desc_clip: np.ndarray, rng: np.random.Generator,
                     shuffle_frames: bool = False) -> torch.Tensor:
    """InfoNCE from each description to the clips of the batch: its own clip against every
    other clip there, with the model's own fused logit as the score. The clips are those of
    the pairs (for a negative pair, a clip of the same trajectory as the description's own:
    the hard negative) and the descriptions' own clips. A clip that is the description's own
    counts as a positive wherever it appears."""
    desc = pairs.desc[idx]
    own = desc_clip[desc]
    cands = np.unique(np.concatenate([own, pairs.clip[idx]]))
    v = model.encode_frames(FramesAndTokens.clip_frames(inp, cands, rng, shuffle_frames))  # (M, w)
    t = model.encode_text(*FramesAndTokens.description_tokens(inp, desc))  # (K, w)
    K, M = len(desc), len(cands)
    scores = model.logit(v.unsqueeze(0).expand(K, M, -1).reshape(K * M, -1),
                         t.unsqueeze(1).expand(K, M, -1).reshape(K * M, -1)).view(K, M)
    positive = torch.from_numpy(cands[None, :] == own[:, None])
    return (torch.logsumexp(scores, 1) - torch.logsumexp(scores.masked_fill(~positive, float("-inf")), 1)).mean()


def training_subset(ds, n: int, seed: int = 0) -> np.ndarray:
    """Clip ids of about ``n`` training clips: every human training clip, then exploration
    rollouts whole (their sections are each other's negatives) in a seeded order until ``n``."""
    train = np.nonzero(ds.split == "train")[0]
    source, trajectory = ds.clips["source"], ds.clips["trajectory"]
    human = train[source[train] == "human"]
    explore = train[source[train] != "human"]
    names, which = np.unique(trajectory[explore], return_inverse=True)
    rollouts = np.split(explore[np.argsort(which, kind="stable")], np.cumsum(np.bincount(which))[:-1])
    order = np.arange(len(names))
    np.random.default_rng(seed).shuffle(order)
    keep, count = [human], len(human)
    for k in order:  # one pass over the rollouts, not one scan of every clip per rollout
        if count >= n:
            break
        keep.append(rollouts[k])
        count += len(rollouts[k])
    return np.sort(np.concatenate(keep))


def _is_alignment_run(folder: Path) -> bool:
    cfg_path = folder / "config.json"
    theirs = read_json(cfg_path, "an alignment run's config") if cfg_path.is_file() else {}  # a damaged one is named
    return theirs.get("model") in MODELS and "train_config" in theirs


def train(data: str | Path, out: str | Path, cfg: TrainConfig, model_overrides: dict | None = None, log=print) -> dict:
    if cfg.model not in MODELS:
        raise ExtlearnError(f"model {cfg.model!r}: expected one of {', '.join(MODELS)}")
    cfg = cfg.check().resolved()
    if cfg.loss not in LOSSES:
        raise ExtlearnError(f"loss {cfg.loss!r}: expected one of {', '.join(LOSSES)}")
    kind = MODELS[cfg.model]
    if cfg.loss not in kind.losses:
        raise ExtlearnError(f"loss {cfg.loss}: a {kind.name} model trains with {' or '.join(kind.losses)} only (the "
                            "contrastive term needs separate clip and text encodings)", setting="loss")
    torch.manual_seed(cfg.seed)
    ds = load_dataset(data)
    out = check_output(out, "out", folder=True)
    try:
        model_cfg = kind.config(**(model_overrides or {}))
    except TypeError as e:
        raise ExtlearnError(f"model setting: not a field of the {cfg.model} model config ({e})") from None

    for f in dc_fields(model_cfg):  # a value of the field's own type (an integer may stand for a float)
        default, value = f.default, getattr(model_cfg, f.name)
        if f.name in (model_overrides or {}) and not (
                type(value) is type(default) or (isinstance(default, float) and type(value) is int)):
            raise ExtlearnError(f"model setting {f.name}={value!r}: expected {type(default).__name__} like {default!r}")
    claim_folder(out, "an alignment run", ours=_is_alignment_run)
    inp = Inputs.load(ds, cfg.image_encoder, cfg.text_encoder, need_frames="image" in kind.features)
    kind.fit(model_cfg, inp)
    # The data set's absolute path: `align eval RUN` must find it from any working directory.
    data_ref = {"path": str(Path(ds.path).resolve()), "created": ds.card["created"]}
    config = run_config(cfg.model, model_cfg, cfg, inp.image_encoder, inp.text_encoder, data_ref)

    with exclusive(out / ".lock", str(out)):
        return _train(ds, inp, out, cfg, config, log)


def _same_settings(old: dict, config: dict) -> bool:
    """The same training and model settings; a setting added since ``old`` was written counts at
    its default (so a run from before it still resumes)."""
    return (asdict(TrainConfig(**old["train_config"])) == config["train_config"]
            and old["model_config"] == config["model_config"])


def _resume(out: Path, model, opt, config: dict, log) -> dict:
    """The run's state: read back with its weights and optimiser (a run of the same settings
    and data only), or a fresh one with the config written."""
    state_path = out / "state.json"
    state = {"epoch": 0, "best_select_accuracy": -1.0, "best_epoch": 0, "history": [], "done": False}
    # a state.json that is a link, FIFO or folder is refused, not taken for a fresh run and overwritten
    if regular_file(state_path, MAX_JSON_BYTES, "an alignment run's state") is not None:
        old = read_config(out)
        same_data = (old["data"].get("created") == config["data"]["created"]
                     and Path(old["data"].get("path", "")).resolve() == Path(config["data"]["path"]))
        if not _same_settings(old, config) or not same_data:
            raise ExtlearnError(f"{out}: holds a different run (other settings or data); choose another folder")
        state = read_json(state_path, "an alignment run's state")
        from safetensors.torch import load_file

        try:
            int(state["epoch"]), list(state["history"])
            model.load_state_dict(load_file(str(out / "last.safetensors")))
            opt.load_state_dict(torch.load(out / "last_optim.pt", weights_only=True))
        except Exception as e:  # written atomically, so damaged from outside: say how to start again
            raise damaged(out, e, "delete state.json, last.safetensors and last_optim.pt there to train it again "
                                  "from epoch 0") from None
        log(f"resuming {out} after epoch {state['epoch']}")
    else:
        if (out / "config.json").is_file():  # a run killed before its first epoch: ours only if the same run
            old = read_config(out)
            if not _same_settings(old, config):
                raise ExtlearnError(f"{out}: holds a different run (other settings or data); choose another folder")
        atomic_write_text(out / "config.json", json.dumps(config, indent=2) + "\n")
    return state


def _epoch(model, opt, inp: Inputs, ds, pairs, cfg: TrainConfig, rng: np.random.Generator,
           epoch: int) -> tuple[float, int]:
    """One pass over ``pairs`` in a random order: the summed loss and the pairs seen."""
    model.train()
    order = rng.permutation(len(pairs))
    total, n = 0.0, 0
    with tqdm(range(0, len(order), cfg.batch), desc=f"epoch {epoch}", unit="batch", leave=False, disable=None) as bar:
        for s in bar:
            idx = order[s : s + cfg.batch]
            logits = model(*batch_inputs(cfg.model, inp, pairs, idx, rng, cfg.shuffle_frames))
            loss = F.binary_cross_entropy_with_logits(logits, torch.from_numpy(pairs.target[idx]))
            if cfg.loss == "bce+nce":  # match pairs only: a progress pair's window is part its description's own
                match = idx[pairs.match[idx]]
                if len(match):
                    loss = loss + contrastive_loss(model, inp, pairs, match[: cfg.nce_pairs], ds.desc_clip, rng,
                                                   cfg.shuffle_frames)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            total += float(loss.detach()) * len(idx)
            n += len(idx)
    return total, n


def _train(ds, inp: Inputs, out: Path, cfg: TrainConfig, config: dict, log) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.json"
    model = build_model(config)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    state = _resume(out, model, opt, config, log)
    if state["done"]:
        log(f"{out}: already finished (best select accuracy {state['best_select_accuracy']:.4f} "
            f"at epoch {state['best_epoch']})")
        return state

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(out / "tb"))
    only = None if cfg.train_clips is None else training_subset(ds, cfg.train_clips, cfg.seed)
    train_sampler = PairSampler(ds, "train", cfg.scheme, only)
    if only is not None:
        log(f"training on {len(train_sampler.clips)} of {int((ds.split == 'train').sum())} training clips")
    changed = {}  # change -> (share, anchor clip -> row of its changed description in inp's texts)
    for change, share in (("reordered", cfg.reordered_negatives), ("altered", cfg.altered_negatives)):
        if share:
            clips, texts = counterfactual_descriptions(ds, train_sampler.clips, change)
            inp, first = inp.with_texts(*more_text_features(ds, texts, change, cfg.text_encoder))
            changed[change] = (share, {int(c): first + j for j, c in enumerate(clips)})
            log(f"{change} negatives: {len(clips)} of {len(train_sampler.clips)} training anchors have one")
    select_draws = judged_draws(ds, "select", cfg.eval_pairs)
    for epoch in range(state["epoch"] + 1, cfg.epochs + 1):
        t0 = time.monotonic()
        rng = np.random.default_rng(cfg.seed * 1000 + epoch)
        n_progress = round(cfg.pairs_per_epoch * cfg.progress_pairs)
        n_span = round(cfg.pairs_per_epoch * cfg.span_pairs)
        draw = cfg.seed * 1000 + epoch
        pairs = train_sampler.sample(cfg.pairs_per_epoch - n_progress - n_span, seed=draw)
        for change, (share, rows) in changed.items():
            pairs = train_sampler.counterfactual_negatives(pairs, share, rows, seed=draw, change=change)
        if n_progress:
            pairs = Pairs.join(pairs, train_sampler.sample_progress(n_progress, seed=draw))
        if n_span:
            pairs = Pairs.join(pairs, train_sampler.sample_spans(n_span, seed=draw, most=cfg.max_span))
        total, n = _epoch(model, opt, inp, ds, pairs, cfg, rng, epoch)
        train_seconds = time.monotonic() - t0
        sel = judge(model, cfg.model, inp, select_draws, shuffle_frames=cfg.shuffle_frames)
        if not np.isfinite(total):
            raise ExtlearnError(f"{out}: training loss is not finite at epoch {epoch} "
                                f"(learning rate {cfg.lr} too large?)")
        if total / n > MAX_LOSS:  # a chance model's BCE is 0.69, InfoNCE's log(batch): this is divergence
            raise ExtlearnError(f"{out}: training diverged at epoch {epoch} (mean loss {total / n:.3g} > {MAX_LOSS}; "
                                f"learning rate {cfg.lr} too large?); nothing of this epoch was kept as best")
        rec = {"epoch": epoch, "train_loss": total / n,
               **{f"select_{k}": v for k, v in sel.items() if k not in _NOT_LOGGED},
               "train_seconds": round(train_seconds, 1), "pairs_per_second": round(n / train_seconds)}
        for k, v in rec.items():
            if k != "epoch":
                writer.add_scalar(k, v, epoch)
        writer.flush()
        state["history"].append(rec)
        if sel["accuracy_same_room"] > state["best_select_accuracy"]:
            state["best_select_accuracy"], state["best_epoch"] = sel["accuracy_same_room"], epoch
            save_weights(model, out / "best.safetensors")
        save_weights(model, out / "last.safetensors")
        with atomic_path(out / "last_optim.pt") as tmp:
            torch.save(opt.state_dict(), tmp)
        state["epoch"] = epoch
        stop = epoch - state["best_epoch"] >= cfg.patience
        state["done"] = stop or epoch == cfg.epochs
        atomic_write_text(state_path, json.dumps(state, indent=2) + "\n")  # last: the epoch counts once this is written
        log(f"epoch {epoch}: train loss {rec['train_loss']:.4f}  select acc same-room {sel['accuracy_same_room']:.4f}  "
            f"any-section {sel['accuracy']:.4f}  auroc {sel['auroc_same_room']:.4f}  "
            f"({rec['pairs_per_second']} pairs/s)")
        if stop:
            log(f"early stop: no better select-room accuracy for {cfg.patience} epochs")
            break
    writer.close()
    return state
