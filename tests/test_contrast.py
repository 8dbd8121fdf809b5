"""The contrastive potential (issue 42, item 2): phi against other texts on the same input. The
arithmetic by hand and against plain potentials built for each text alone on the same play; the
distractors (the data set's narrator descriptions of the room, fixed per seed, never a human
instruction); bad input in one line with nothing written; old run ids; a short real run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import SHARED, phi_along

from extlearn.cli import main
from extlearn.common.errors import ExtlearnError
from extlearn.data.room_texts import SHIPPED, load_room_texts, normalized, room_segments
from extlearn.experiments.spec import GridSpec, run_id
from extlearn.game import ram as R
from extlearn.game.env import get_preset
from extlearn.game.tasks import TASKS, learn_files, load_instructions, task_instruction
from extlearn.kinds import DEFAULT_BASELINE_TEXT, DEFAULT_CONTRAST_K
from extlearn.rl.args import TrainArgs
from extlearn.shaping.contrast import contrast_texts, distractors, match_probability, room_texts
from extlearn.shaping.potentials import load_potential

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"
DET = get_preset("learn", deterministic=True)
TASK_ROOMS = sorted({t.start_room for t in TASKS.values()})
ACTIONS = np.random.default_rng(3).integers(0, 18, size=40)


def human(learn_dir) -> list[str]:
    return [t for texts in load_instructions(learn_files(learn_dir)[1]).values() for t in texts]


@pytest.mark.unit
def test_contrast_and_baseline_by_hand():
    logits = torch.tensor([[0.3, -1.0, 2.0, 0.0], [-2.0, -2.0, -2.0, -2.0]], dtype=torch.float64)
    e = np.exp(logits.numpy())
    np.testing.assert_allclose(match_probability(logits, "contrast").numpy(), e[:, 0] / e.sum(1))
    assert match_probability(logits, "contrast")[1].item() == pytest.approx(1 / 4)  # all alike: 1 / (K + 1)
    np.testing.assert_allclose(match_probability(logits, "baseline").numpy(), 1 / (1 + np.exp([-1.3, 0.0])))
    np.testing.assert_allclose(match_probability(logits, "none").numpy(), 1 / (1 + np.exp(-logits.numpy()[:, 0])))


def test_distractors_are_the_rooms_descriptions_fixed_by_seed_never_human(learn_dir):
    """Each task room holds enough texts for the default K; K texts are drawn by the seed (the same
    again, others for another seed), span K segments, never say the instruction, and no text of the
    table is one of the 45 human instructions."""
    table = room_texts()
    assert sorted(table) == TASK_ROOMS
    banned = {normalized(t) for t in human(learn_dir)}
    assert not [t for segs in table.values() for s in segs for t in s if normalized(t) in banned]
    for task in TASKS.values():
        words = task_instruction(learn_files(learn_dir)[1], task, 1)
        room = task.start_room
        drawn = distractors(room, DEFAULT_CONTRAST_K, 0, words)
        assert drawn == distractors(room, DEFAULT_CONTRAST_K, 0, words)
        assert drawn != distractors(room, DEFAULT_CONTRAST_K, 1, words)
        assert len(set(drawn)) == DEFAULT_CONTRAST_K and normalized(words) not in {normalized(t) for t in drawn}
        owners = {i for t in drawn for i, s in enumerate(table[room]) if t in s}
        assert len(owners) == min(DEFAULT_CONTRAST_K, len(table[room]))  # one per segment while segments last
    some = table[4][0][0]  # an instruction that is a text of the table: never its own distractor
    pool = sum(map(len, table[4]))
    assert some not in distractors(4, pool - 1, 0, some.upper() + "!")
    with pytest.raises(ExtlearnError, match=f"contrast_k {pool}: room 4 has {pool - 1} narrator descriptions"):
        distractors(4, pool, 0, some)
    with pytest.raises(ExtlearnError, match="room 1 has 0 narrator descriptions .* holds rooms 0, 3, 4, 8, 9, 10"):
        distractors(1, 1, 0, "go left")


def test_room_texts_are_the_data_sets_descriptions(learn_dir, tmp_path):
    """The shipped table is what `extlearn data room-texts` writes, and its texts are the ones a data
    set built from the demo holds for those clips (a short build: the demo's first room-0 clips)."""
    out = tmp_path / "room_texts.json"
    assert main(["data", "room-texts", "--demo", str(DEMO), "--learn-dir", str(learn_dir), "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == json.loads(SHIPPED.read_text())
    assert load_room_texts(out) == load_room_texts()
    ds = tmp_path / "ds"
    assert main(["data", "build", "--demo", str(DEMO), "--out", str(ds), "--explore", "0", "--explore-train", "0",
                 "--demo-frames", "4500"]) == 0
    from extlearn.data.store import load_dataset

    data = load_dataset(ds)
    want, said = [], set()
    for clip in range(len(data)):  # the data set's clips that show room 0 on every frame, in order
        if data.clips["source"][clip] != "human" or set(np.unique(data.ram_trace[clip, :, R.ROOM])) != {0}:
            continue
        new = []
        for text in data.descriptions_of(clip):
            if normalized(text) not in said:
                said.add(normalized(text))
                new.append(text)
        if new:
            want.append({"start": int(data.clips["start_frame"][clip]), "texts": new})
    assert len(want) >= 3 and room_segments(DEMO, rooms=(0,), demo_frames=4500)["segments"][0] == want


def logits_of(p) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return np.log(p) - np.log1p(-p)


@pytest.mark.parametrize("kind", ["ext-learn", "learn"])
def test_phi_is_the_contrast_of_the_plain_potentials_on_the_same_play(kind, tiny_runs, ckpt_dir, learn_dir):
    """contrast: phi is the softmax, over the instruction and its K distractors, of the logits that a
    plain potential built for each text alone reads along the same play; baseline: the sigmoid of
    the instruction's logit minus the baseline text's. Then phi's smoothing takes the mean of that."""
    run = tiny_runs[kind]
    words = task_instruction(learn_files(learn_dir)[1], TASKS[4], 1)
    kw = dict(task=4, ckpt_dir=ckpt_dir, seed=5)
    pot = load_potential(kind, run, words, contrast="contrast", contrast_k=3, **kw)
    texts = pot.contrast_texts
    assert texts == contrast_texts(words, "contrast", 4, 3, 5) and len(texts) == 4 and texts[0] == words
    phi = phi_along(pot, ckpt_dir, ACTIONS, DET)
    plain = np.array([phi_along(load_potential(kind, run, t), ckpt_dir, ACTIONS, DET) for t in texts])
    assert np.ptp(plain, axis=0).max() > 1e-4  # the texts score apart: the test can tell them
    lg = logits_of(plain)
    want = np.exp(lg[0]) / np.exp(lg).sum(0)
    started = plain[0] != 0  # phi is 0 until the first window (ext-learn), as for any potential
    np.testing.assert_allclose(np.array(phi)[started], want[started], rtol=0, atol=2e-5)
    base = phi_along(load_potential(kind, run, words, contrast="baseline", **kw), ckpt_dir, ACTIONS, DET)
    generic = np.array(phi_along(load_potential(kind, run, DEFAULT_BASELINE_TEXT), ckpt_dir, ACTIONS, DET))
    np.testing.assert_allclose(np.array(base)[started], (1 / (1 + np.exp(logits_of(generic) - lg[0])))[started],
                               rtol=0, atol=2e-5)
    if kind == "ext-learn":  # smoothing: the mean of the last two windows' contrast probabilities
        smooth = load_potential(kind, run, words, contrast="contrast", contrast_k=3, smooth=2, **kw)
        seen, match = [], smooth._match

        def recording(envs):
            p = match(envs)
            seen.append(float(p[0]))
            return p

        smooth._match = recording
        got = phi_along(smooth, ckpt_dir, ACTIONS, DET)
        steps = np.array(phi)[started]
        windows = steps[np.r_[True, steps[1:] != steps[:-1]]]  # each window's contrast probability, in order
        np.testing.assert_allclose(seen, windows, rtol=0, atol=1e-6)
        assert len(seen) > 3 and got[-1] == pytest.approx((seen[-1] + seen[-2]) / 2, abs=1e-6)


def test_contrast_through_onnx_scores_as_torch(tiny_runs, ckpt_dir):
    """The contrast is part of the exported network: onnxruntime gives torch's phi, at any batch."""
    words = "climb down the ladder"
    for contrast in ("contrast", "baseline"):
        p = [load_potential("ext-learn", tiny_runs["ext-learn"], words, task=4, contrast=contrast, runtime=r)
             for r in ("torch", "onnx")]
        for n in (1, 3):
            w = np.random.default_rng(n).normal(size=(n, 15, p[0].rows.shape[2])).astype(np.float32)
            np.testing.assert_allclose(p[1].score(w), p[0].score(w), rtol=0, atol=2e-6)


def one_line(capsys, code: int, *needles) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: "), err
    for n in needles:
        assert n in err[0], err[0]


def test_bad_contrast_settings_get_one_line_and_nothing_is_written(tiny_runs, learn_dir, tmp_path, capsys):
    base = ["rl", "train", "--task", "10", "--steps", "64", "--eval-steps", "0", "--learn-dir", str(learn_dir),
            "--reward", "ext-learn", "--align-model", str(tiny_runs["ext-learn"])]
    room9 = sum(map(len, room_texts()[9]))
    random = ["rl", "train", "--task", "10", "--learn-dir", str(learn_dir), "--reward", "random"]
    cases = [(["--phi-contrast", "contrast", "--contrast-k", "0"], "--contrast-k 0: expected a whole number"),
             (["--phi-contrast", "contrast", "--contrast-k", str(room9 + 1)],
              f"--contrast-k {room9 + 1}: room 9 has {room9} narrator descriptions"),
             (["--phi-contrast", "baseline", "--baseline-text", ""], "baseline_text: expected words"),
             (["--phi-contrast", "baseline", "--baseline-text", "\x07"], "baseline_text: control character U+0007"),
             (["--phi-contrast", "baseline", "--baseline-text", "\x1b[31mgo"], "control character U+001B"),
             (["--contrast-k", "4"], "--contrast-k is for phi_contrast contrast, not none"),
             (["--phi-contrast", "contrast"], "--phi-contrast contrast: reward random reads no reward model")]
    for i, (extra, needle) in enumerate(cases):
        out = tmp_path / f"r{i}"
        one_line(capsys, main((random if i == len(cases) - 1 else base) + ["--out", str(out)] + extra), needle)
        assert not out.exists(), extra
    with pytest.raises(ExtlearnError, match="baseline_text 'Climb down the ladder.': says the instruction itself"):
        load_potential("learn", tiny_runs["learn"], "climb down the ladder", contrast="baseline",
                       baseline_text="Climb down the ladder.")
    with pytest.raises(ExtlearnError, match="phi_contrast baseline: reward random reads no reward model"):
        load_potential("random", None, "", contrast="baseline")


@pytest.mark.unit
def test_contrast_settings_leave_old_run_ids_and_grids_as_they_were():
    plain = TrainArgs(task=4, out="", reward="none", steps=50_000, seed=0, preset="fast", learn_dir="x")
    assert run_id(plain) == "t04-none-s0-e8a302552a"
    v3 = dict(task=5, out="", reward="ext-learn", align_model="sha256:a832df8a84f6af65", steps=100_000, seed=0,
              preset="fast", lam=1.0, phi_smooth=4, shaping="kept", learn_dir="x")
    assert run_id(TrainArgs(**v3)) == "t05-ext-learn-i1-s0-5e0a316639"  # results/verify-report/v3
    contrast = TrainArgs(**v3, phi_contrast="contrast").identity()
    from extlearn.data import table_digest

    # the distractors' table is named by its content, as the model is
    assert contrast == {**TrainArgs(**v3).identity(), "phi_contrast": "contrast", "room_texts": table_digest()}
    assert TrainArgs(**v3, phi_contrast="contrast", contrast_k=4).identity()["contrast_k"] == 4
    baseline = TrainArgs(**v3, phi_contrast="baseline", baseline_text="a man").identity()
    assert baseline["baseline_text"] == "a man" and "contrast_k" not in baseline
    spec = GridSpec(tasks=[4], rewards=["none", "random", "ext-learn"], seeds=[0], steps=100,
                    settings={"phi_contrast": "contrast", "contrast_k": 4}).validate()
    assert {r.reward: (r.phi_contrast, r.contrast_k) for r in spec.runs()} == {
        "none": ("none", DEFAULT_CONTRAST_K), "random": ("none", DEFAULT_CONTRAST_K), "ext-learn": ("contrast", 4)}


def test_rl_train_with_a_contrastive_phi_runs(tiny_runs, learn_dir, tmp_path, capsys):
    out = tmp_path / "contrast"
    assert main(["rl", "train", "--task", "4", "--steps", "64", "--eval-steps", "0", "--learn-dir", str(learn_dir),
                 "--reward", "ext-learn", "--align-model", str(tiny_runs["ext-learn"]), "--phi-contrast", "contrast",
                 "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["identity"]["phi_contrast"] == "contrast" and result["steps"] >= 64
    words = task_instruction(learn_files(learn_dir)[1], TASKS[4], 1)
    assert result["contrast_texts"] == distractors(4, DEFAULT_CONTRAST_K, 0, words)
