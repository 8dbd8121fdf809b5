"""Alignment models on a tiny real data set (a slice of the demo, real encoders)."""

import json

import numpy as np
import pytest
import torch
from conftest import SHARED
from safetensors.torch import load_file, save_file

from extlearn.align import metrics as metrics_mod
from extlearn.align.checkpoint import load_model
from extlearn.align.evaluate import evaluate, plot_reliability
from extlearn.align.features import Inputs, batch_inputs
from extlearn.align.train import TrainConfig, train
from extlearn.cli import main
from extlearn.common.errors import ExtlearnError
from extlearn.data.build import BuildConfig, build
from extlearn.data.counterfactual import counterfactual_descriptions
from extlearn.data.pairs import PairSampler
from extlearn.data.store import load_dataset
from extlearn.models.ext_learn import ExtLearn, ExtLearnConfig

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"
TINY = {"width": 32, "layers": 1, "heads": 2, "dropout": 0.0}  # frames_in="centered" by default

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("align")
    # train, select and test rooms
    build(DEMO, root / "ds", BuildConfig(explore=30, explore_train=0, demo_frames=11_500, stride=150))
    ds = load_dataset(root / "ds")
    inp = Inputs.load(ds, "efficientnet-lite0", "minilm")
    return root, ds, inp


def quick_cfg(**kw):
    # BCE alone: these tests are about the labels and the machinery (the contrastive term has its own test)
    base = dict(epochs=2, pairs_per_epoch=512, eval_pairs=256, batch=64, lr=1e-3, patience=5,
                image_encoder="efficientnet-lite0", loss="bce")
    base.update(kw)
    return TrainConfig(**base)


def test_features_are_cached(tiny):
    root, ds, inp = tiny
    assert inp.frames.shape == (len(ds), 15, 1280) and inp.tokens.shape[0] == len(ds.desc_text)
    again = Inputs.load(ds, "efficientnet-lite0", "minilm", build=False)  # read, not recomputed
    assert torch.equal(again.frames, inp.frames)


def test_cached_features_match_on_the_fly_encoding(tiny):
    from extlearn.data.clip import ClipPlayer
    from extlearn.encoders.cache import frame_features
    from extlearn.encoders.features import ImageFeatures

    _, ds, inp = tiny
    spec = "efficientnet-lite0,efficientnet-lite0-motion"
    cached = np.concatenate([np.asarray(frame_features(ds, n)[0][:2]) for n in spec.split(",")], 2)
    image = ImageFeatures(spec)
    for i in range(2):
        screens = ClipPlayer().play(ds.start_ram[i], ds.actions[i], tuple(range(150)))
        live = image.encode_at(screens, range(0, 150, 10))
        np.testing.assert_allclose(cached[i].astype(np.float32), live, rtol=2e-3, atol=2e-3)
    assert cached.shape[2] == 1280 + 2320  # pooled appearance + motion (pooled + grid)


def test_tiny_model_overfits_tiny_data(tiny):
    _, ds, inp = tiny
    torch.manual_seed(0)
    pairs = PairSampler(ds, "train").sample(128, seed=0)
    model = ExtLearn(ExtLearnConfig(**TINY))
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    rng = np.random.default_rng(0)
    idx = np.arange(len(pairs))
    y = torch.from_numpy(pairs.label).float()
    for _ in range(150):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(
            model(*batch_inputs("ext-learn", inp, pairs, idx, rng)), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        acc = ((model(*batch_inputs("ext-learn", inp, pairs, idx, rng)) > 0) == y.bool()).float().mean()
    assert acc >= 0.95


def test_mask_ignores_padding(tiny):
    _, ds, inp = tiny
    model = ExtLearn(ExtLearnConfig(**TINY)).eval()
    pairs = PairSampler(ds, "train").sample(16, seed=1)
    frames, tokens, mask = batch_inputs("ext-learn", inp, pairs, np.arange(16), np.random.default_rng(0))
    assert (~mask).any()
    garbage = tokens.clone()
    garbage[~mask] = torch.randn(int((~mask).sum()), tokens.shape[-1]) * 10
    with torch.no_grad():
        assert torch.allclose(model(frames, tokens, mask), model(frames, garbage, mask), atol=1e-5)
        changed = tokens.clone()
        changed[mask] += 1.0
        assert not torch.allclose(model(frames, tokens, mask), model(frames, changed, mask))


def _killed_in_epoch_2(real):
    """score_pairs, interrupted at epoch 2's first judged draw (each epoch judges two)."""
    calls = {"n": 0}

    def scored(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    return scored


def test_train_save_load_identical_and_resume(tiny, tmp_path, monkeypatch):
    root, ds, inp = tiny
    cfg = quick_cfg(epochs=3)
    real = metrics_mod.score_pairs
    monkeypatch.setattr(metrics_mod, "score_pairs", _killed_in_epoch_2(real))
    with pytest.raises(KeyboardInterrupt):
        train(ds.path, tmp_path / "run", cfg, TINY, log=lambda m: None)
    assert json.loads((tmp_path / "run" / "state.json").read_text())["epoch"] == 1
    monkeypatch.setattr(metrics_mod, "score_pairs", real)
    state = train(ds.path, tmp_path / "run", cfg, TINY, log=lambda m: None)
    assert [h["epoch"] for h in state["history"]] == [1, 2, 3] and state["done"]
    assert any((tmp_path / "run" / "tb").iterdir())

    model, rcfg = load_model(tmp_path / "run", "last")
    again, _ = load_model(tmp_path / "run", "last")
    pairs = PairSampler(ds, "test").sample(32, seed=3)
    args = batch_inputs("ext-learn", inp, pairs, np.arange(32), np.random.default_rng(0))
    with torch.no_grad():
        assert torch.equal(model(*args), again(*args))
    assert rcfg["encoders"]["image"].startswith("image-efficientnet-lite0") and rcfg["model_config"]["width"] == 32


def test_shuffled_labels_give_chance(tiny, monkeypatch):
    _, ds, inp = tiny
    real_sample = PairSampler.sample

    def shuffled(self, n, seed=0):
        p = real_sample(self, n, seed)
        if n != 256:  # training pairs only; the judged select pairs keep their true labels
            p.label = np.random.default_rng(seed).permutation(p.label)
        return p

    monkeypatch.setattr(PairSampler, "sample", shuffled)
    state = train(ds.path, ds.path.parent / "shuffled", quick_cfg(epochs=3, pairs_per_epoch=2048), TINY,
                  log=lambda m: None)
    accs = [h["select_accuracy_same_room"] for h in state["history"]] + [h["select_accuracy"] for h in state["history"]]
    assert all(abs(a - 0.5) < 0.12 for a in accs), accs


def test_learn_baseline_trains(tiny, tmp_path):
    _, ds, _ = tiny
    state = train(ds.path, tmp_path / "learn", quick_cfg(model="learn"), {"width": 32}, log=lambda m: None)
    assert state["epoch"] == 2 and 0 <= state["best_select_accuracy"] <= 1


# slow: task retrieval and phi rise over 45 instructions and 15 tasks, twice, then phi on play: 542 s of a
# 73-min suite; the default run evaluates pairs in test_eval_finds_the_data_from_any_directory
@pytest.mark.slow
def test_eval_and_score_commands(tiny, learn_dir, tmp_path, capsys):
    _, ds, _ = tiny
    train(ds.path, tmp_path / "run", quick_cfg(epochs=1), TINY, log=lambda m: None)
    assert main(["align", "eval", str(tmp_path / "run"), "--learn-dir", str(learn_dir), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["split"]["test_rooms"] == [0, 3, 4, 8, 9, 10] and len(result["split"]["train_rooms"]) == 14
    for split in ("test", "select"):
        for key in ("accuracy", "accuracy_same_room", "auroc", "auroc_same_room", "text_prior_accuracy"):
            assert 0 <= result[split][key] <= 1, (split, key)
        assert result[split]["pairs"] == 256
        assert 0 < result[split]["milestone_threshold"] <= 1 and result[split]["milestone_fpr"] == 0.05
        clips = np.unique(ds.desc_clip[ds.split[ds.desc_clip] == split])
        for change, name in (("reordered", "order"), ("altered", "altered")):
            assert result[split][f"{name}_clips"] == len(counterfactual_descriptions(ds, clips, change)[0])
            if result[split][f"{name}_clips"]:
                assert all(0 <= result[split][k] <= 1 for k in (f"{name}_accuracy", f"{name}_accuracy_shuffled_frames"))
    for key in ("task_retrieval_top1", "task_retrieval_top3"):
        assert 0 <= result[key] <= 1
    assert result["instructions"] == 45
    rise = result["phi_rise"]
    assert rise["tasks"] == 15 and 0 <= rise["own_above_others"] <= 15 and 0 <= rise["own_above_random"] <= 15
    assert [t["task"] for t in rise["per_task"]] == list(range(1, 16))
    again = evaluate(tmp_path / "run", learn_dir)  # the same fixed draws and episodes: the same numbers
    assert again["test"] == result["test"] and again["phi_rise"] == rise
    assert main(["align", "eval", str(tmp_path / "run"), "--learn-dir", str(learn_dir), "--phi-on-play",
                 "--epsilon", "0", "--max-steps", "40", "--json"]) == 0
    play = json.loads(capsys.readouterr().out)["phi_on_play"]
    assert play["tuning"]["tasks"] == [4, 8] and play["report"]["tasks"] == [5, 7, 10, 11]
    assert [t["task"] for t in play["all"]["per_task"]] == list(range(1, 16))
    assert all(0 <= t["mean_phi"] <= 1 for t in play["all"]["per_task"]) and play["settings"]["epsilons"] == [0.0]
    pairs = tmp_path / "pairs.jsonl"
    pairs.write_text('{"start_frame": 0, "text": "climb down the ladder"}\n'
                     '{"start_frame": 400, "text": "jump over the skull"}\n')
    assert main(["align", "score", str(tmp_path / "run"), "--demo", str(DEMO), "--pairs", str(pairs), "--json"]) == 0
    probs = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert len(probs) == 2 and all(0 <= p <= 1 for p in probs)


def test_eval_finds_the_data_from_any_directory(tiny, tmp_path, monkeypatch, capsys):
    """A run trained on a relative data path is evaluated from another working directory."""
    root, ds, _ = tiny
    monkeypatch.chdir(root)
    train("ds", tmp_path / "run", quick_cfg(epochs=1), TINY, log=lambda m: None)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    result = evaluate(tmp_path / "run")
    assert result["test"]["pairs"] == 256
    for split in ("test", "select"):  # calibration: the bins hold every same-room pair and give its ECE
        bins = result[split]["reliability_same_room"]
        assert sum(b["pairs"] for b in bins) == 256 and all(b["lo"] <= b["mean_prob"] <= b["hi"] for b in bins)
        ece = sum(b["pairs"] / 256 * abs(b["positive_rate"] - b["mean_prob"]) for b in bins)
        assert result[split]["ece_same_room"] == pytest.approx(ece) and 0 <= ece <= 1
    assert plot_reliability(result, tmp_path / "rel.png").stat().st_size > 5000
    state = train(root / "ds", tmp_path / "run", quick_cfg(epochs=1), TINY, log=lambda m: None)  # the same run
    assert state["done"] and state["epoch"] == 1
    # for choices: the select rooms only, and phi on the tuning tasks' play only
    assert main(["align", "eval", str(tmp_path / "run"), "--select-only", "--learn-dir", str(SHARED / "learn"),
                 "--phi-on-play", "--words-on-play", "--epsilon", "0", "--max-steps", "20", "--json"]) == 0
    chosen = json.loads(capsys.readouterr().out)
    assert "select" in chosen and "test" not in chosen and "task_retrieval_top1" not in chosen
    assert chosen["select"] == result["select"]  # the same fixed draws
    play, words = chosen["phi_on_play"], chosen["words_on_play"]
    assert set(play) == {"tuning", "all", "settings"} and play["all"]["tasks"] == [4, 8]
    assert set(words) == {"tuning", "all", "settings"} and words["all"]["tasks"] == [4, 8]  # the same rollouts
    assert [r["steps"] for r in words["all"]["per_task"]] == [r["steps"] for r in play["all"]["per_task"]]
    run = str(tmp_path / "run")
    assert main(["align", "eval", run, "--select-only", "--reliability", str(tmp_path / "r.png")]) == 2
    assert "not with --select-only" in capsys.readouterr().err and not (tmp_path / "r.png").exists()


def test_calibration_error_by_hand():
    from extlearn.align.metrics import calibration

    # bin [0, 0.1): mean P 0.05, half true -> 0.45 over half the pairs; bin [0.9, 1]: 0.95 vs all true
    ece, bins = calibration(np.array([0.05, 0.05, 0.95, 1.0]), np.array([0, 1, 1, 1]))
    assert ece == pytest.approx(0.5 * 0.45 + 0.5 * 0.025)
    assert [(b["lo"], b["pairs"]) for b in bins] == [(0.0, 2), (0.9, 2)]
    rng = np.random.default_rng(0)  # labels drawn at their own probability: calibrated, ECE near 0
    p = rng.random(20_000)
    assert calibration(p, rng.random(20_000) < p)[0] < 0.02
    assert calibration(np.full(1000, 0.9), np.zeros(1000))[0] == pytest.approx(0.9)  # confident and wrong


def test_fit_temperature_finds_the_temperature_labels_were_drawn_at():
    from extlearn.align.calibrate import _nll, fit_temperature

    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 4.0, 40_000)  # an over-confident model: the truth is sigmoid(z / 3)
    y = (rng.random(len(z)) < 1 / (1 + np.exp(-z / 3))).astype(float)
    t = fit_temperature(z, y)
    assert t == pytest.approx(3.0, rel=0.05)
    assert _nll(z, y, t) < _nll(z, y, 1.0) and _nll(z, y, t) <= min(_nll(z, y, t * 1.1), _nll(z, y, t / 1.1))
    assert fit_temperature(z / 3, y) == pytest.approx(1.0, rel=0.05)  # calibrated already: left alone


def _both_models():
    """A tiny LEARN and a tiny Ext-LEARN, each with a batch of its inputs."""
    from extlearn.models.learn import Learn, LearnConfig

    torch.manual_seed(0)
    return ((Learn(LearnConfig(width=16)), (torch.rand(5, 18), torch.randn(5, 384))),
            (ExtLearn(ExtLearnConfig(**TINY, frame_dim=8, token_dim=12, max_tokens=6)),
             (torch.randn(5, 15, 8), torch.randn(5, 6, 12), torch.ones(5, 6, dtype=torch.bool))))


def test_a_temperature_divides_each_models_logit():
    from extlearn.align.checkpoint import apply_temperature

    for model, args in _both_models():
        model.eval()
        with torch.no_grad():
            raw = model(*args)
            torch.testing.assert_close(apply_temperature(model, 2.5)(*args), raw / 2.5, rtol=1e-5, atol=1e-6)


def test_calibrate_writes_a_temperature_every_reader_applies(tiny, tmp_path, capsys):
    from extlearn.align.checkpoint import model_digest
    from extlearn.align.metrics import pair_logits

    _, ds, inp = tiny
    run = tmp_path / "run"
    train(ds.path, run, quick_cfg(epochs=1), TINY, log=lambda m: None)
    before, raw_digest = evaluate(run), model_digest(run)
    assert before["temperature"] == 1.0 and before["digest"] == raw_digest
    assert main(["align", "calibrate", str(run), "--method", "temperature"]) == 0
    cal = json.loads(capsys.readouterr().out)
    t = cal["temperature"]
    assert json.loads((run / "calibration.json").read_text())["temperature"] == t and 0.05 <= t <= 20
    assert cal["fit_to"] == raw_digest == model_digest(run, calibrated=False)
    assert cal["digest"] == model_digest(run) != raw_digest  # runs that name it get a new identity
    assert cal["select_log_loss"]["after"] <= cal["select_log_loss"]["before"]
    assert cal["fit_on"] == {"split": "select", "schemes": ["same-room", "trajectory"], "seeds": [20_101, 20_102],
                             "pairs": 2 * 256}
    pairs = PairSampler(ds, "test", "same-room").sample(64, seed=5)
    z_raw = pair_logits(load_model(run, calibrated=False)[0], "ext-learn", inp, pairs)
    z_cal = pair_logits(load_model(run)[0], "ext-learn", inp, pairs)
    np.testing.assert_allclose(z_cal, z_raw / t, rtol=1e-4, atol=1e-5)
    after = evaluate(run)
    assert after["temperature"] == t and after["digest"] == cal["digest"]
    for split in ("test", "select"):  # a temperature keeps every ranking
        assert after[split]["auroc_same_room"] == pytest.approx(before[split]["auroc_same_room"], abs=1e-6)
    # weights that change under it: the stale temperature is refused in one line, never applied
    state = load_file(str(run / "best.safetensors"))
    save_file({k: v + 0.01 if v.is_floating_point() else v for k, v in state.items()}, str(run / "best.safetensors"))
    with pytest.raises(ExtlearnError, match="calibration.json: fit to model .*align calibrate"):
        load_model(run)
    (run / "calibration.json").unlink()
    assert model_digest(run) == model_digest(run, calibrated=False)
    st = json.loads((run / "state.json").read_text())
    (run / "state.json").write_text(json.dumps({**st, "done": False}))
    assert main(["align", "calibrate", str(run)]) == 2
    assert "not a finished run" in capsys.readouterr().err and not (run / "calibration.json").exists()



def test_an_isotonic_map_bends_a_curve_one_temperature_cannot():
    """A model sure of its negatives but wrong about a tenth of them, and over-confident at the
    top (the shape of reward model 3's reliability curve): one temperature leaves a large ECE
    on fresh pairs, the isotonic map fit on other pairs nearly removes it, and never reorders."""
    from scipy.special import expit

    from extlearn.align.calibrate import _probs, fit_isotonic, fit_temperature
    from extlearn.align.metrics import auroc, calibration

    rng = np.random.default_rng(0)

    def draw(n):
        z = rng.normal(-2.0, 5.0, n).astype(np.float32).astype(np.float64)
        return z, (rng.random(n) < 0.1 + 0.8 * expit(z)).astype(float)

    z, y = draw(40_000)
    z2, y2 = draw(40_000)
    knots, values = fit_isotonic(z, y)
    assert len(knots) >= 10 and np.all(np.diff(knots) > 0) and np.all(np.diff(values) > 0)
    t = fit_temperature(z, y)
    assert calibration(expit(z2 / t), y2)[0] > 0.05
    q = _probs(z2, "isotonic", (knots, values))
    assert calibration(q, y2)[0] < 0.02
    assert np.all(np.diff(q[np.argsort(z2, kind="stable")]) >= 0)  # ties at worst, never an inversion
    assert auroc(q, y2) == pytest.approx(auroc(expit(z2), y2), abs=1e-6)
    with pytest.raises(ExtlearnError, match="ranks no better than chance"):
        fit_isotonic(z, (z < 0).astype(float))  # true share falls with the logit: one pooled block


def test_a_monotone_logit_is_piecewise_linear_through_its_knots_and_follows_each_models_head():
    from extlearn.align.checkpoint import MonotoneLogit, apply_calibration

    g = MonotoneLogit([-1.0, 0.0, 2.0], [-3.0, 0.5, 1.5])
    z = torch.tensor([-11.0, -1.0, -0.5, 0.0, 1.0, 2.0, 12.0])
    e = MonotoneLogit.END_SLOPE
    want = torch.tensor([-3.0 - 10 * e, -3.0, -1.25, 0.5, 1.0, 1.5, 1.5 + 10 * e])
    torch.testing.assert_close(g(z), want, rtol=0, atol=1e-6)
    for model, args in _both_models():
        model.eval()
        with torch.no_grad():
            raw = model(*args)
            cal = {"method": "isotonic", "knots": [-1.0, 0.0, 2.0], "values": [-3.0, 0.5, 1.5]}
            torch.testing.assert_close(apply_calibration(model, cal)(*args), g(raw), rtol=0, atol=1e-6)


def test_calibrate_isotonic_end_to_end(tiny, tmp_path, capsys):
    """``align calibrate`` (isotonic, the default) on a tiny trained run: the map is written, every
    reader applies it, rankings stay, and the digest differs from the raw run's and from a
    temperature's; a damaged map is refused in one line."""
    from extlearn.align.checkpoint import MonotoneLogit, model_digest
    from extlearn.align.metrics import pair_logits

    _, ds, inp = tiny
    run = tmp_path / "run"
    train(ds.path, run, quick_cfg(epochs=1), TINY, log=lambda m: None)
    before, raw_digest = evaluate(run), model_digest(run)
    assert before["calibration"] is None
    assert main(["align", "calibrate", str(run), "--method", "temperature"]) == 0
    t_digest = json.loads(capsys.readouterr().out)["digest"]
    assert main(["align", "calibrate", str(run)]) == 0  # isotonic: the default
    cal = json.loads(capsys.readouterr().out)
    assert cal["method"] == "isotonic" and cal["fit_to"] == raw_digest
    assert cal["digest"] == model_digest(run) and len({raw_digest, t_digest, cal["digest"]}) == 3
    # (on 512 fit pairs of a one-epoch model the fit's own ECE is noise; quality is the test above)
    assert all(0 <= cal[k][w] < 1 for k in ("select_ece", "select_log_loss") for w in ("before", "after"))
    pairs = PairSampler(ds, "test", "same-room").sample(64, seed=5)
    z_raw = pair_logits(load_model(run, calibrated=False)[0], "ext-learn", inp, pairs)
    z_cal = pair_logits(load_model(run)[0], "ext-learn", inp, pairs)
    with torch.no_grad():
        want = MonotoneLogit(cal["knots"], cal["values"])(torch.from_numpy(z_raw)).numpy()
    np.testing.assert_allclose(z_cal, want, rtol=1e-5, atol=1e-5)
    assert np.all(np.diff(z_cal[np.argsort(z_raw, kind="stable")]) >= 0)  # no pair reordered
    after = evaluate(run)
    assert after["calibration"] == "isotonic" and after["temperature"] == 1.0 and after["digest"] == cal["digest"]
    for split in ("test", "select"):  # ties at float32 resolution where the map is flat move AUROC a hair
        assert after[split]["auroc_same_room"] == pytest.approx(before[split]["auroc_same_room"], abs=1e-3)
    stored = json.loads((run / "calibration.json").read_text())
    (run / "calibration.json").write_text(json.dumps({**stored, "values": stored["values"][::-1]}))
    with pytest.raises(ExtlearnError, match="calibration.json: knots / values: expected .*strictly increasing"):
        load_model(run)
    (run / "calibration.json").write_text(json.dumps({**stored, "method": "platt"}))
    with pytest.raises(ExtlearnError, match="method 'platt': expected one of temperature, isotonic"):
        load_model(run)

# ------------------------------------------------------------------ bad input
def test_checkpoint_with_a_missing_tensor(tiny, tmp_path):
    _, ds, _ = tiny
    train(ds.path, tmp_path / "run", quick_cfg(epochs=1), TINY, log=lambda m: None)
    w = tmp_path / "run" / "best.safetensors"
    state = load_file(str(w))
    state.pop("head.1.weight")
    save_file(state, str(w))
    with pytest.raises(ExtlearnError, match="missing tensor 'head.1.weight'"):
        load_model(tmp_path / "run")
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    cfg["version"] = 7
    (tmp_path / "run" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ExtlearnError, match="version 7"):
        load_model(tmp_path / "run")


def test_a_damaged_checkpoint_on_resume_says_what_to_do(tiny, tmp_path):
    _, ds, _ = tiny
    cfg = quick_cfg(epochs=1, model="learn")
    train(ds.path, tmp_path / "run", cfg, {"width": 32}, log=lambda m: None)
    for name, damage in (("last_optim.pt", b"\x80\x04 not a checkpoint"), ("last.safetensors", b"\x00" * 16)):
        (tmp_path / "run" / name).write_bytes(damage)
        with pytest.raises(ExtlearnError, match=r"run: damaged checkpoint \(.*\); delete state.json, last.safetensors "
                                                 "and last_optim.pt there to train it again from epoch 0"):
            train(ds.path, tmp_path / "run", cfg, {"width": 32}, log=lambda m: None)


def test_wrong_encoder_and_missing_features(tiny, tmp_path):
    root, ds, _ = tiny
    train(ds.path, tmp_path / "run", quick_cfg(epochs=1), TINY, log=lambda m: None)
    with pytest.raises(ExtlearnError, match="trained on image encoder"):
        load_model(tmp_path / "run", image_encoder="image-resnet18-abc")
    cfg_path = tmp_path / "run" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg["encoders"]["text"] = "text-bert-base-uncased-hub-t32"  # another text encoder's features
    cfg_path.write_text(json.dumps(cfg))
    with pytest.raises(ExtlearnError, match="trained on text features 'text-bert-base-uncased-hub-t32'"):
        evaluate(tmp_path / "run")  # before any number, with or without --learn-dir
    build(DEMO, tmp_path / "bare", BuildConfig(explore=0, explore_train=0, demo_frames=400))
    with pytest.raises(ExtlearnError, match="no text features.*extlearn align features"):
        Inputs.load(load_dataset(tmp_path / "bare"), "efficientnet-lite0", "minilm", build=False)


# ------------------------------------------------------------------ data scale, oracle, objective
def test_oracle_track_is_where_the_locator_sees_the_player(tiny):
    """The RAM oracle (a diagnostic) and the pixel agent track agree on position and motion
    wherever the locator sees the player: the oracle differs only in what perception misses."""
    from extlearn.encoders.cache import frame_features
    from extlearn.encoders.features import ImageFeatures

    _, ds, _ = tiny
    oracle = np.asarray(frame_features(ds, "oracle-track")[0], dtype=np.float32)
    pixels = np.asarray(frame_features(ds, "agent-track")[0], dtype=np.float32)
    assert oracle.shape == (len(ds), 15, 15)
    seen = (pixels[..., 4] == 1) & (pixels[..., 5] == 1) & (oracle[..., 5] == 1)
    assert seen.mean() > 0.9
    for k, least in enumerate((0.99, 0.99, 0.9, 0.9)):  # x, y, dx, dy (the head's centroid shifts with the pose)
        a, b = oracle[..., k][seen], pixels[..., k][seen]
        assert np.corrcoef(a, b)[0, 1] > least, k
    scale = np.array([160, 210, 8, 8])
    assert np.median(np.abs(oracle[..., :2][seen] - pixels[..., :2][seen]) * scale[:2]) <= 3  # px
    with pytest.raises(ExtlearnError, match="reads RAM"):
        ImageFeatures("oracle-track").encode_at(np.zeros((20, 210, 160, 3), np.uint8), [0])


def test_training_subset_keeps_rollouts_whole(tiny):
    from extlearn.align.train import training_subset

    _, ds, _ = tiny
    train_clips = np.nonzero(ds.split == "train")[0]
    src, traj = ds.clips["source"], ds.clips["trajectory"]
    human = train_clips[src[train_clips] == "human"]
    explore = train_clips[src[train_clips] != "human"]
    assert len(set(traj[explore])) >= 2
    n = len(human) + 1  # one rollout more than the human clips
    sub = training_subset(ds, n, seed=0)
    assert set(human) <= set(sub) and len(sub) >= n and len(sub) < len(train_clips)
    kept = set(traj[np.setdiff1d(sub, human)])
    assert all((t in kept) == (i in set(sub)) for i, t in zip(explore, traj[explore], strict=True))  # whole rollouts
    assert (np.array_equal(sub, training_subset(ds, n, seed=0))
            and not np.array_equal(sub, training_subset(ds, n, seed=1)))
    assert len(training_subset(ds, 10**9)) == len(train_clips)


def test_contrastive_loss_learns_and_is_refused_for_learn(tiny, tmp_path):
    from extlearn.align.train import contrastive_loss

    _, ds, inp = tiny
    torch.manual_seed(0)
    pairs = PairSampler(ds, "train", "trajectory").sample(48, seed=0)
    model = ExtLearn(ExtLearnConfig(**TINY))
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    idx = np.arange(len(pairs))
    rng = np.random.default_rng(0)
    first = float(contrastive_loss(model, inp, pairs, idx, ds.desc_clip, rng))
    for _ in range(60):
        loss = contrastive_loss(model, inp, pairs, idx, ds.desc_clip, rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert np.isfinite(first) and float(loss) < 0.5 * first
    state = train(ds.path, tmp_path / "nce", quick_cfg(epochs=1, loss="bce+nce", nce_pairs=16), TINY,
                  log=lambda m: None)
    assert state["epoch"] == 1 and np.isfinite(state["history"][0]["train_loss"])
    with pytest.raises(ExtlearnError, match="a learn model trains with bce only"):
        train(ds.path, tmp_path / "learn-nce", quick_cfg(model="learn", loss="bce+nce"), {"width": 32},
              log=lambda m: None)


def test_default_loss_is_the_models_and_is_recorded(tiny, tmp_path):
    from extlearn.align.config import TrainConfig as Config

    assert Config().resolved().loss == "bce+nce" and Config(model="learn").resolved().loss == "bce"
    _, ds, _ = tiny
    train(ds.path, tmp_path / "learn", quick_cfg(model="learn", loss=None, epochs=1), {"width": 32}, log=lambda m: None)
    assert json.loads((tmp_path / "learn" / "config.json").read_text())["train_config"]["loss"] == "bce"


def test_a_diverging_model_is_a_failure_not_a_result(tiny, tmp_path):
    """--lr 10 blows the loss up: one line naming the run folder, and no best weights."""
    _, ds, _ = tiny
    with pytest.raises(ExtlearnError, match="diverged|not finite"):
        train(ds.path, tmp_path / "run", quick_cfg(epochs=1, lr=10.0), TINY, log=lambda m: None)
    assert not (tmp_path / "run" / "best.safetensors").exists()


def test_a_misspelt_text_encoder_is_one_line_at_once():
    from extlearn.encoders.registry import make_text_encoder
    from extlearn.encoders.text import DOWNLOAD_ENV

    with pytest.raises(ExtlearnError, match=f"cannot load it.*{DOWNLOAD_ENV}=1") as e:
        make_text_encoder("bert-bsae-uncased")
    assert "\n" not in str(e.value)


def test_progress_pairs_reach_the_loss_and_runs_from_before_them_resume(tiny, tmp_path, monkeypatch):
    """With ``progress_pairs`` a share of each epoch's pairs carries soft targets into the BCE
    term (seen at the loss, not assumed); a run whose config predates the setting resumes."""
    import extlearn.align.train as train_mod

    root, ds, inp = tiny
    seen = []
    real = train_mod.F.binary_cross_entropy_with_logits

    def spy(logits, target, *a, **k):
        seen.append(target.detach().clone())
        return real(logits, target, *a, **k)

    monkeypatch.setattr(train_mod.F, "binary_cross_entropy_with_logits", spy)
    train(ds.path, tmp_path / "progress", quick_cfg(epochs=1, progress_pairs=0.5), TINY, log=lambda m: None)
    targets = torch.cat(seen)
    soft = ((targets > 0) & (targets < 1)).float().mean()
    assert len(targets) == 512 and 0.05 < soft <= 0.5, soft  # progress pairs: half, most part-done
    assert json.loads((tmp_path / "progress" / "config.json").read_text())["train_config"]["progress_pairs"] == 0.5
    monkeypatch.setattr(train_mod.F, "binary_cross_entropy_with_logits", real)

    train(ds.path, tmp_path / "old", quick_cfg(epochs=1), TINY, log=lambda m: None)
    cfg_path = tmp_path / "old" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    del cfg["train_config"]["progress_pairs"]  # as written before the setting existed
    cfg_path.write_text(json.dumps(cfg))
    said = []
    state = train(ds.path, tmp_path / "old", quick_cfg(epochs=1), TINY, log=said.append)  # known as the same run
    assert state["epoch"] == 1 and any("already finished" in m for m in said)
    with pytest.raises(ExtlearnError, match="different run"):
        train(ds.path, tmp_path / "old", quick_cfg(epochs=1, progress_pairs=0.5), TINY, log=lambda m: None)


@pytest.mark.parametrize("change", ["reordered", "altered"])
def test_counterfactual_negatives_reach_the_model_with_their_own_text_features(tiny, tmp_path, monkeypatch, change):
    import extlearn.align.train as train_mod

    root, ds, inp = tiny
    seen = []
    real = train_mod.batch_inputs

    def spy(model_name, inputs, pairs, idx, *a, **k):
        seen.append((inputs.tokens.shape[0], pairs.desc[idx], pairs.label[idx]))
        return real(model_name, inputs, pairs, idx, *a, **k)

    monkeypatch.setattr(train_mod, "batch_inputs", spy)
    said = []
    train(ds.path, tmp_path / "run", quick_cfg(epochs=1, **{f"{change}_negatives": 0.25}), TINY, log=said.append)
    rows = seen[0][0]
    desc = np.concatenate([d for _, d, _ in seen])
    label = np.concatenate([lab for _, _, lab in seen])
    D = len(ds.desc_text)
    assert rows > D and (desc < rows).all() and 0.1 < (desc >= D).mean() < 0.3 and (label[desc >= D] == 0).all()
    assert any(f"{change} negatives" in m for m in said)
    cache = [p for p in (ds.path / "features").glob(f"*/{change}/meta.json")]
    assert len(cache) == 1 and json.loads(cache[0].read_text())["rows"] == rows - D


@pytest.mark.parametrize("change,name", [("reordered", "order"), ("altered", "altered")])
def test_counterfactual_accuracy_pairs_each_clip_with_its_own_description_changed(tiny, change, name):
    """``order_accuracy`` / ``altered_accuracy`` compare, clip by clip, the own description with
    the same events in another order / with one word changed: a model that reads no text ties
    every pair (exactly 0.5), and one that reads the frames as a bag (no temporal encoding)
    scores the same with its frames shuffled."""
    from extlearn.align.metrics import counterfactual_accuracy

    _, ds, inp = tiny
    torch.manual_seed(0)
    acc = f"{name}_accuracy"
    blind = ExtLearn(ExtLearnConfig(**TINY, use_text=False)).eval()
    m = counterfactual_accuracy(blind, "ext-learn", inp, ds, "test", "minilm", change=change)
    assert m[f"{name}_clips"] > 10 and m[acc] == 0.5 and m[f"{acc}_shuffled_frames"] == 0.5
    bag = ExtLearn(ExtLearnConfig(**TINY, temporal=False)).eval()
    m = counterfactual_accuracy(bag, "ext-learn", inp, ds, "test", "minilm", change=change)
    assert m[acc] != 0.5 and m[acc] == pytest.approx(m[f"{acc}_shuffled_frames"], abs=0.02)
    ordered = ExtLearn(ExtLearnConfig(**TINY)).eval()
    assert 0 <= counterfactual_accuracy(ordered, "ext-learn", inp, ds, "test", "minilm", change=change)[acc] <= 1


def test_span_pairs_reach_the_model_as_frames_gathered_over_consecutive_clips(tiny, tmp_path, monkeypatch):
    import extlearn.align.train as train_mod

    _, ds, inp = tiny
    seen = []
    real = train_mod.batch_inputs

    def spy(model_name, inputs, pairs, idx, *a, **k):
        if pairs.frames_at is not None:
            seen.append((pairs.clip[idx], pairs.frames_at[idx]))
        return real(model_name, inputs, pairs, idx, *a, **k)

    monkeypatch.setattr(train_mod, "batch_inputs", spy)
    state = train(ds.path, tmp_path / "run", quick_cfg(epochs=1, span_pairs=0.25, max_span=3), TINY, log=lambda m: None)
    assert state["done"]
    clip = np.concatenate([c for c, _ in seen])
    rows = np.concatenate([r for _, r in seen])
    own = (rows == clip[:, None] * 15 + np.arange(15)).all(1)
    assert len(clip) == 512 and 0 < (~own).sum() < 128  # a quarter are span pairs, some longer than a clip
    x, _, _ = batch_inputs("ext-learn", inp, PairSampler(ds, "train", "same-room").sample_spans(8, seed=1, most=3),
                           np.arange(8), np.random.default_rng(0))
    spans = PairSampler(ds, "train", "same-room").sample_spans(8, seed=1, most=3).frames_at
    torch.testing.assert_close(x, inp.frames.reshape(-1, inp.frames.shape[2])[torch.from_numpy(spans)].float())
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())["train_config"]
    assert cfg["span_pairs"] == 0.25 and cfg["max_span"] == 3
    with pytest.raises(ExtlearnError, match="span_pairs 0.5: LEARN reads action frequencies"):
        quick_cfg(model="learn", span_pairs=0.5).check()


def test_calibrate_checks_where_it_writes_before_it_fits(tiny, tmp_path, capsys):
    """A calibration.json that is a folder is named before the fit, not after it (issue 45)."""
    _, ds, _ = tiny
    run = tmp_path / "run"
    train(ds.path, run, quick_cfg(epochs=1), TINY, log=lambda m: None)
    (run / "calibration.json").mkdir()
    assert main(["align", "calibrate", str(run), "--method", "temperature", "--data", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "calibration.json" in err[0] and "a folder, not a file" in err[0], err


@pytest.mark.parametrize("form", ["run", "./run", "deeper/still/run", "absolute"])
def test_align_train_resumes_with_paths_as_users_type_them(tiny, tmp_path, monkeypatch, capsys, form):
    """From a temporary current folder, ``--data`` relative and ``--out`` as a one-part folder, ``./NAME``,
    a deeper relative path or an absolute one: a run killed in epoch 2 resumes after epoch 1; a
    damaged checkpoint is one line naming the folder; ``align calibrate`` writes into the run."""
    import os
    from pathlib import Path

    _, ds, _ = tiny
    monkeypatch.chdir(tmp_path)
    out = str(tmp_path / "run") if form == "absolute" else form
    argv = ["align", "train", "--data", os.path.relpath(ds.path, tmp_path), "--out", out, "--model", "learn",
            "--epochs", "2", "--pairs-per-epoch", "512", "--eval-pairs", "256", "--batch", "64", "--loss", "bce"]
    real = metrics_mod.score_pairs
    monkeypatch.setattr(metrics_mod, "score_pairs", _killed_in_epoch_2(real))
    assert main(argv) == 130
    monkeypatch.setattr(metrics_mod, "score_pairs", real)
    state = Path(out) / "state.json"
    assert json.loads(state.read_text())["epoch"] == 1
    optim = Path(out) / "last_optim.pt"
    kept = optim.read_bytes()
    optim.write_bytes(b"\x80\x04 not a checkpoint")
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{Path(out)}: damaged checkpoint" in err[0] and "unexpected" not in err[0], err
    optim.write_bytes(kept)
    assert main(argv) == 0
    assert [h["epoch"] for h in json.loads(state.read_text())["history"]] == [1, 2]
    assert main(["align", "calibrate", out, "--method", "temperature", "--pairs", "100"]) == 0
    assert (Path(out) / "calibration.json").is_file()


def test_a_run_config_without_its_data_sets_date_is_one_line(tiny, tiny_runs, capsys):
    """A config that names no ``created`` of its data set (foreign, or made by hand) is one line naming
    it, not a KeyError on the last-resort net (found by tests/test_flag_sweep.py)."""
    _, ds, _ = tiny
    assert main(["align", "eval", str(tiny_runs["learn"]), "--data", str(ds.path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.json: data: no 'created'" in err[0] and "unexpected" not in err[0], err
