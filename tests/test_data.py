"""The data set on small slices of the real demo: replay, exact clip regeneration, narrator
events on play whose content is known, pairs, storage and bad input."""

import json
import os
import shutil

import numpy as np
import pytest
from conftest import SHARED

from extlearn.common.errors import ExtlearnError
from extlearn.data import narrator
from extlearn.data.build import BuildConfig, build
from extlearn.data.clip import FRAME_INDICES, ClipPlayer
from extlearn.data.demo import load_demo, replay_demo
from extlearn.data.learn_format import action_frequencies, load_annotations, read_action_labels
from extlearn.data.pairs import Pairs, PairSampler
from extlearn.data.splits import SELECT_ROOMS, SPLITS, TEST_ROOMS, TRAIN_ROOMS, split_of
from extlearn.data.store import load_dataset
from extlearn.game import ram as R
from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.solutions import load_solution
from extlearn.game.tasks import TASKS, start_ram

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"


@pytest.fixture(scope="module")
def demo_slice():
    demo = load_demo(DEMO, max_frames=1200)  # 12 segments: room 1 and the way to room 2
    return demo, replay_demo(demo)


# reaches room 12, the first select room
SMALL = BuildConfig(explore=40, explore_train=0, demo_frames=11_500, stride=150)


@pytest.fixture(scope="module")
def small_ds(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "small"
    build(DEMO, out, SMALL)
    return load_dataset(out)


def test_demo_slice_replays_onto_every_checkpoint(demo_slice):
    demo, rep = demo_slice
    assert demo.frames == 1200 and rep.segments == 12
    assert rep.mismatches == []
    # 11 segment ends have a checkpoint to land on; all but the first (played from reset, which
    # leaves a few timer bytes apart) match it byte for byte
    assert rep.exact_segments == 10
    assert rep.rams[0, 3] == 1 and rep.rams[-1, 3] != 1  # starts in room 1, has left it by frame 1200


def test_clip_regenerates_bit_exactly_mid_segment(demo_slice):
    demo, rep = demo_slice
    s = 250  # starts mid-segment, crosses two checkpoints
    frames, rams = ClipPlayer().play(rep.rams[s], demo.actions[s : s + 150], FRAME_INDICES, trace=True)
    np.testing.assert_array_equal(rams, rep.rams[s : s + 151])
    # the same frames from a continuous replay starting at the previous checkpoint
    ale = make_ale()
    ale.reset_game()
    write_ram(ale, demo.checkpoint_rams[1])  # frame 200
    want = []
    for f in range(200, s + 150):
        ale.act(int(demo.actions[f]))
        if f >= s and (f - s) in FRAME_INDICES:
            want.append(ale.getScreenRGB())
    np.testing.assert_array_equal(frames, np.stack(want))
    assert frames.shape == (15, 210, 160, 3)


def _solution_trace(task_id, ckpt_dir):
    rec = load_solution(task_id)
    ale = make_ale()
    ale.reset_game()
    write_ram(ale, start_ram(TASKS[task_id], ckpt_dir))
    for _ in range(rec["noops"] * rec["frameskip"]):
        ale.act(0)
    actions = np.repeat(np.array(rec["actions"], dtype=np.uint8), rec["frameskip"])
    rams = [ale.getRAM().copy()]
    for a in actions:
        ale.act(int(a))
        rams.append(ale.getRAM().copy())
    return np.array(rams), actions


def kinds(evs):
    return [(e.kind, e.direction, e.obj) for e in evs]


def test_narrator_on_stored_solutions(ckpt_dir):
    ev4 = kinds(narrator.events(*_solution_trace(4, ckpt_dir)))
    assert ev4 == [("climb", "down", "ladder")]
    ev14 = kinds(narrator.events(*_solution_trace(14, ckpt_dir)))
    assert ("pickup", None, "key") in ev14 and ev14[-1] == ("climb", "down", "rope")
    assert ev14.index(("pickup", None, "key")) < ev14.index(("climb", "down", "rope"))
    ev13 = kinds(narrator.events(*_solution_trace(13, ckpt_dir)))
    assert ev13[0] == ("climb", "up", "rope") and ("pickup", None, "key") in ev13
    ev7 = kinds(narrator.events(*_solution_trace(7, ckpt_dir)))
    assert ("pickup", None, "jewel") in ev7 and ("climb", "down", "ladder") in ev7


def test_narrator_room_change_death_and_idle(task_ale):
    def trace(ale, action, frames):
        rams, acts = [ale.getRAM().copy()], []
        for _ in range(frames):
            ale.act(action)
            acts.append(action)
            rams.append(ale.getRAM().copy())
        return np.array(rams), np.array(acts)

    assert kinds(narrator.events(*trace(task_ale(1), 3, 150)))[0] == ("room", "right", None)  # RIGHT off room 0
    ev = kinds(narrator.events(*trace(task_ale(11), 4, 150)))  # LEFT off room 8's platform
    assert ev[-2:] == [("fall", "down", None), ("die", None, None)]
    assert kinds(narrator.events(*trace(task_ale(14), 0, 150))) == [("idle", None, None)]


def test_descriptions_vary_and_are_reproducible():
    evs = [narrator.Event("climb", 0, 40, "down", "ladder"), narrator.Event("walk", 40, 100, "left")]
    a = narrator.descriptions(evs, 6, seed=3)
    assert a == narrator.descriptions(evs, 6, seed=3) and len(set(a)) == 6
    joined = " ".join(a).lower()
    assert ("ladder" in joined or "stairs" in joined) and "left" in joined
    for d in a:  # temporal order: the climb is said before the walk
        low = d.lower()
        assert low.find("left") > max(low.find("ladder"), low.find("stairs"), low.find("lader"))


def test_every_frame_of_a_clip_is_in_its_split(small_ds):
    """Judged by the room of every frame (not the first): the demo walks from training rooms
    into task rooms, and those clips are dropped, not kept on either side."""
    ds = small_ds
    for i in range(len(ds)):
        rooms = set(np.unique(ds.ram_trace[i][:, R.ROOM]).tolist())
        assert {split_of(r) for r in rooms} == {ds.split[i]}, (i, rooms, ds.split[i])
    dropped = ds.card["split"]["dropped_crossing"]
    assert dropped["human"] > 0 and ds.card["counts"]["human_clips"] + dropped["human"] == (11_500 - 150) // 150 + 1
    assert {"train", "select", "test"} == set(ds.split)
    assert not (set(TRAIN_ROOMS) & set(SELECT_ROOMS)) and not (set(SELECT_ROOMS) & set(TEST_ROOMS))
    assert set(TEST_ROOMS) == {0, 3, 4, 8, 9, 10} and len(TRAIN_ROOMS) == 14 and len(SELECT_ROOMS) == 4


def test_small_build_loads_and_pairs(small_ds):
    ds = small_ds
    c = ds.card["counts"]
    assert c["explore_clips"] + ds.card["split"]["dropped_crossing"]["explore"] == 40
    assert c["descriptions"] == 8 * c["human_clips"] + 2 * c["explore_clips"]
    # stored traces regenerate from start RAM + actions
    i = int(np.nonzero(ds.clips["source"] == "explore")[0][3])
    _, rams = ClipPlayer().play(ds.start_ram[i], ds.actions[i], trace=True)
    np.testing.assert_array_equal(rams, ds.ram_trace[i])
    for split in SPLITS:
        for scheme in ("same-room", "trajectory"):
            p = PairSampler(ds, split, scheme).sample(2000, seed=1)
            assert abs(p.label.mean() - 0.5) < 0.05
            assert (ds.split[p.clip] == split).all() and (ds.split[ds.desc_clip[p.desc]] == split).all()
            pos, neg = p.label == 1, p.label == 0
            assert (ds.desc_clip[p.desc[pos]] == p.clip[pos]).all()
            anchor = ds.desc_clip[p.desc[neg]]
            same_traj = ds.clips["trajectory"][anchor] == ds.clips["trajectory"][p.clip[neg]]
            gap = np.abs(ds.clips["start_frame"][anchor] - ds.clips["start_frame"][p.clip[neg]])
            assert (gap[same_traj] >= 150).all() and (anchor != p.clip[neg]).all()  # never an overlapping section
            same_room = ds.clips["room"][anchor] == ds.clips["room"][p.clip[neg]]
            assert (same_traj | same_room).all()
            if scheme == "same-room":
                assert same_room.all()
    lp = PairSampler(ds, "train", scheme="learn").sample(2000, seed=2)
    assert 0.15 < lp.random_actions.mean() < 0.35 and not lp.random_actions[lp.label == 1].any()


@pytest.mark.parametrize("scheme", ["same-room", "trajectory"])
def test_labels_cannot_be_read_from_the_text_or_the_clip_alone(small_ds, scheme):
    """Each description is a positive as often as a negative, and so is each clip: label
    rates learnt per description string and per event signature on one draw predict a fresh
    draw at chance (the old sampler gave 0.575 on the full data set)."""
    from extlearn.align.metrics import TextPrior, event_signatures

    ds = small_ds
    sampler = PairSampler(ds, "train", scheme)
    prior = TextPrior(ds, sampler.sample(100_000, seed=1), event_signatures(ds))
    fresh = sampler.sample(100_000, seed=2)
    assert abs(prior.accuracy(fresh) - 0.5) < 0.01
    rate = np.bincount(fresh.desc, weights=fresh.label, minlength=len(ds.desc_text))
    seen = np.bincount(fresh.desc, minlength=len(ds.desc_text))
    assert abs(rate.sum() / seen.sum() - 0.5) < 0.01
    many = seen >= 200  # per description: a positive half the time, within sampling noise
    assert many.sum() > 10 and np.abs(rate[many] / seen[many] - 0.5).max() < 0.15
    # per clip shown: as a negative about as often as a positive (exactly, where balance exists)
    assert np.median(np.abs(sampler.negative_rate() - 0.5)) < 0.02


def test_full_human_part(tmp_path):
    """The whole demo: 1,059 clips, of which those that cross the split are dropped; still at
    least the paper's 6,870 human descriptions, every room."""
    build(DEMO, tmp_path / "full", BuildConfig(explore=300, explore_train=0))
    card = load_dataset(tmp_path / "full").card
    c = card["counts"]
    assert c["human_clips"] + card["split"]["dropped_crossing"]["human"] == 1059
    assert c["human_clips"] >= 800 and 8 * c["human_clips"] >= 6870 and c["rooms"] == 24


def test_learn_formats(learn_dir, tmp_path):
    clips = read_action_labels(learn_dir / "action_labels.txt")
    assert len(clips.trajectory) == 2694 and len(set(clips.trajectory)) == 20 and clips.actions.shape == (2694, 150)
    f = action_frequencies(clips.actions[:3])
    assert f.shape == (3, 18) and np.allclose(f.sum(1), 1)
    assert [a["sentence"] for a in load_annotations(learn_dir / "test_lang_data.pkl")][9] == "climb down the ladder"
    bad = tmp_path / "labels.txt"
    bad.write_text("traj/clip_1.mp4 1 2 3\n")
    with pytest.raises(ExtlearnError, match="labels.txt:1"):
        read_action_labels(bad)


# ------------------------------------------------------------------ bad input
def test_wrong_and_truncated_demo(tmp_path, ckpt_dir):
    with pytest.raises(ExtlearnError, match="no such file"):
        load_demo(tmp_path / "missing.demo")
    trunc = tmp_path / "cut.demo"
    trunc.write_bytes(DEMO.read_bytes()[:100_000])
    with pytest.raises(ExtlearnError, match="cut.demo"):
        load_demo(trunc)
    wrong = tmp_path / "wrong.demo"
    wrong.write_bytes((ckpt_dir / "ckpt-6.npy").read_bytes())
    with pytest.raises(ExtlearnError, match="wrong.demo"):
        load_demo(wrong)


def _copy(ds, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(ds.path, dst)
    return dst


def test_missing_or_corrupt_array_and_unknown_version(small_ds, tmp_path):
    d = _copy(small_ds, tmp_path)
    (d / "actions.npy").unlink()
    with pytest.raises(ExtlearnError, match="actions.npy: missing"):
        load_dataset(d)
    d = _copy(small_ds, tmp_path / "b")
    blob = (d / "ram_trace.npy").read_bytes()
    (d / "ram_trace.npy").write_bytes(blob[: len(blob) // 3])
    with pytest.raises(ExtlearnError, match="ram_trace.npy"):
        load_dataset(d)
    d = _copy(small_ds, tmp_path / "c")
    card = json.loads((d / "dataset.json").read_text())
    card["version"] = 99
    (d / "dataset.json").write_text(json.dumps(card))
    with pytest.raises(ExtlearnError, match="version 99"):
        load_dataset(d)


def test_interrupted_build_leaves_nothing_that_loads(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = narrator.events

    def ctrl_c_midway(*a, **k):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(narrator, "events", ctrl_c_midway)
    with pytest.raises(KeyboardInterrupt):
        build(DEMO, tmp_path / "ds", BuildConfig(explore=0, explore_train=0, demo_frames=3000))
    assert os.listdir(tmp_path) in ([], [".ds.lock"])  # at most the build's lock file (free once it ended)
    with pytest.raises(ExtlearnError, match="not a data-set folder"):
        load_dataset(tmp_path / "ds")


def test_existing_output_is_not_overwritten(small_ds):
    with pytest.raises(ExtlearnError, match="already exists"):
        build(DEMO, small_ds.path, BuildConfig(explore=0, explore_train=0, demo_frames=300))


def test_version_1_data_sets_are_refused_with_the_command_that_rebuilds(small_ds, tmp_path):
    d = _copy(small_ds, tmp_path)
    card = json.loads((d / "dataset.json").read_text())
    card["version"] = 1  # split by the first frame's room only: leaks across the split
    (d / "dataset.json").write_text(json.dumps(card))
    with pytest.raises(ExtlearnError, match="version 1 .*extlearn data build"):
        load_dataset(d)


def test_training_and_select_room_exploration_add_clips_there_only(small_ds, tmp_path):
    """`--explore-train N` / `--explore-select M`: N more clips, each wholly in the training
    rooms, then M wholly in the select rooms, appended after the build without them, whose clips
    (and so the test rooms' pairs) stay as they were; the test rooms get none."""
    from dataclasses import replace

    out = build(DEMO, tmp_path / "more", replace(SMALL, explore_train=40, explore_select=30))
    more = load_dataset(tmp_path / "more")
    n = len(small_ds)
    assert len(more) == n + 70 and out["build"]["explore_train"] == 40 and out["build"]["explore_select"] == 30
    for k in ("trajectory", "split", "start_frame", "room"):
        assert np.array_equal(more.clips[k][:n], small_ds.clips[k]), k
    assert more.desc_text[: len(small_ds.desc_text)] == small_ds.desc_text
    added = ((slice(n, n + 40), "train", TRAIN_ROOMS), (slice(n + 40, None), "select", SELECT_ROOMS))
    for extra, split, rooms in added:
        assert set(more.split[extra]) == {split}
        assert all(set(r[:, R.ROOM]) <= set(rooms) for r in more.ram_trace[extra])
        assert not set(more.clips["trajectory"][extra]) & set(small_ds.clips["trajectory"])
    assert more.card["counts"]["select_clips"] == small_ds.card["counts"]["select_clips"] + 30
    assert more.card["counts"]["test_clips"] == small_ds.card["counts"]["test_clips"]
    with pytest.raises(ExtlearnError, match="explore_select"):
        build(DEMO, tmp_path / "bad", replace(SMALL, explore_select=-1))


def test_narrator_sees_the_spider_and_the_laser_gates():
    """Narrator 2 on the human demo: the jump over room 4's spider (demo frame 8,300) and the
    walk through room 0's laser gate (frame 8,900), which narrator 1 said without either."""
    demo = load_demo(DEMO, max_frames=9_100)
    rams = replay_demo(demo).rams
    spider = kinds(narrator.events(rams[8300:8451], demo.actions[8300:8450]))
    assert rams[8300, R.ROOM] == 4 and ("jump", "right", "spider") in spider
    laser = kinds(narrator.events(rams[8900:9051], demo.actions[8900:9050]))
    assert rams[8900, R.ROOM] == 0 and ("laser", "right", None) in laser
    text = " ".join(narrator.descriptions(narrator.events(rams[8900:9051], demo.actions[8900:9050]), 4, seed=0)).lower()
    assert "laser" in text or "force field" in text
    still = kinds(narrator.events(rams[8300:8451], demo.actions[8300:8450]))  # no gate in room 4
    assert all(k[0] != "laser" for k in still)


def test_progress_pairs_target_the_share_of_the_descriptions_events_done(small_ds):
    """A progress pair is a description with an earlier window of its own clip's trajectory that
    overlaps the clip; its target is the share of the described events (read from the clip's RAM
    by the narrator) done by that window's last frame, each by the share of its frames, counted
    here by hand."""
    import dataclasses

    from extlearn.data.progress import completed

    ds = small_ds
    sampler = PairSampler(ds, "train", "same-room")  # its exploration rollouts are cut with stride 50
    p = sampler.sample_progress(400, seed=1)
    anchor = ds.desc_clip[p.desc]
    start, traj = ds.clips["start_frame"], ds.clips["trajectory"]
    assert not p.match.any() and (traj[anchor] == traj[p.clip]).all() and (ds.split[p.clip] == "train").all()
    gap = start[anchor] - start[p.clip]
    assert (gap > 0).all() and (gap < 150).all()  # earlier, overlapping
    for i in range(0, 400, 37):
        evs = narrator.described(narrator.events(ds.ram_trace[anchor[i]], ds.actions[anchor[i]]))
        done = sum(min(max((150 - gap[i] - e.start) / max(e.end - e.start, 1), 0), 1) for e in evs)
        assert evs[0].kind != "idle" and p.target[i] == pytest.approx(done / len(evs))
    assert 0.05 < p.target.mean() < 0.95 and ((p.target > 0) & (p.target < 1)).any()
    assert (p.label == (p.target == 1)).all()
    spans = np.array([[0, 100], [100, 101], [110, 150]])  # a walk, a pick-up, a climb
    assert completed(spans, 150) == 1.0 and completed(spans, 50) == pytest.approx(0.5 / 3)
    assert completed(spans, 101) == pytest.approx(2 / 3) and completed(spans, 0) == 0.0
    # the match pairs beside them are unchanged: their target is their label
    m = sampler.sample(100, seed=1)
    assert m.match.all() and (m.target == m.label).all()
    # a data set narrated by another narrator version, or cut without overlapping windows, is refused
    old = dataclasses.replace(ds, card={**ds.card, "narrator_version": narrator.NARRATOR_VERSION - 1})
    with pytest.raises(ExtlearnError, match="narrator version"):
        PairSampler(old, "train", "same-room").sample_progress(10)
    human = np.nonzero(ds.clips["source"] == "human")[0]  # stride 150 here: no overlapping windows
    with pytest.raises(ExtlearnError, match="earlier overlapping window"):
        PairSampler(ds, "train", "same-room", only=human).sample_progress(10)


@pytest.mark.unit
def test_reordering_changes_the_order_of_what_is_described_and_keeps_a_death_last():
    import random

    from extlearn.data.narrator import Event, reordered

    climb, walk, jump = Event("climb", 0, 40, "down", "ladder"), Event("walk", 41, 80, "left"), Event("jump", 81, 95)
    die = Event("die", 100, 101)
    keys = [e.key() for e in (climb, walk, jump)]
    for seed in range(20):
        order = reordered([climb, walk, jump], random.Random(seed))
        assert sorted(map(str, (e.key() for e in order))) == sorted(map(str, keys)) and [e.key() for e in order] != keys
        with_death = reordered([climb, walk, die], random.Random(seed))
        assert with_death[-1].kind == "die" and [e.kind for e in with_death] == ["walk", "climb", "die"]
    assert reordered([climb], random.Random(0)) is None  # one event: no other order
    assert reordered([walk, die], random.Random(0)) is None  # the death stays last: no other order either


@pytest.mark.unit
def test_altering_changes_one_word_of_what_is_described_and_nothing_else():
    import random

    from extlearn.data.narrator import Event, altered, describe

    climb, walk, key = Event("climb", 0, 40, "down", "ladder"), Event("walk", 41, 80, "left"), Event("pickup", 81, 82,
                                                                                                      obj="key")
    skull, die = Event("jump", 85, 95, obj="skull"), Event("die", 100, 101)
    evs = [climb, walk, key, skull]
    seen = set()
    for seed in range(40):
        out = altered(evs, random.Random(seed))
        diff = [i for i, (a, b) in enumerate(zip(evs, out, strict=True)) if a.key() != b.key()]
        assert len(out) == len(evs) and len(diff) == 1  # one event changed, in place; the order stays
        i = diff[0]
        seen.add(i)
        a, b = evs[i], out[i]
        assert a.kind == b.kind and (a.start, a.end) == (b.start, b.end)
        if a.kind in ("climb", "walk"):
            assert (a.direction, b.direction) in (("down", "up"), ("left", "right")) and a.obj == b.obj
        else:
            assert b.obj != a.obj and b.obj is not None
        assert describe(out, random.Random(0)) != describe(evs, random.Random(0))
    assert seen == {0, 1, 2, 3}  # each alterable event gets its turn
    assert altered([walk, die], random.Random(0))[-1] == die  # a death is never the changed one
    jump, fall, idle = Event("jump", 0, 10, "left"), Event("fall", 11, 30), Event("idle", 31, 90)
    assert altered([jump, fall, idle, die], random.Random(0)) is None  # nothing said in a word that can change


def test_counterfactual_negatives_are_the_anchors_own_clip_with_its_description_changed(small_ds):
    from extlearn.data.counterfactual import counterfactual_descriptions

    ds = small_ds
    sampler = PairSampler(ds, "train", "same-room")
    made = {}
    for change, lo in (("reordered", 0.3), ("altered", 0.5)):
        clips, texts = counterfactual_descriptions(ds, sampler.clips, change)
        again = counterfactual_descriptions(ds, sampler.clips, change)
        assert np.array_equal(clips, again[0]) and texts == again[1]  # the same texts each time
        assert lo < len(clips) / len(sampler.clips) < 1.0  # a clip of one event has no other order
        for c, t in zip(clips, texts, strict=True):
            assert t not in ds.descriptions_of(c)
        made[change] = clips, texts
    clips = made["reordered"][0]
    D = len(ds.desc_text)
    rows = {int(c): D + j for j, c in enumerate(clips)}
    pairs = sampler.sample(4000, seed=3)
    same = sampler.counterfactual_negatives(pairs, 0.0, rows, seed=3)
    assert all(np.array_equal(getattr(same, f), getattr(pairs, f)) for f in type(pairs).__dataclass_fields__)
    hard = sampler.counterfactual_negatives(pairs, 0.25, rows, seed=3)
    swapped = hard.desc >= D
    anchor = ds.desc_clip[pairs.desc]
    has = np.isin(anchor, clips)
    assert np.array_equal(hard.label, pairs.label) and (hard.label[swapped] == 0).all()
    assert (hard.clip[swapped] == anchor[swapped]).all() and not hard.match[swapped].any()
    assert abs(swapped.sum() / ((pairs.label == 0) & has).sum() - 0.5) < 0.06  # half the negatives that can be
    keep = ~swapped
    assert (hard.clip[keep] == pairs.clip[keep]).all() and (hard.desc[keep] == pairs.desc[keep]).all()
    # a second change takes other negatives only: the first's stay as they were
    alt = made["altered"][0]
    E = D + len(clips)
    both = sampler.counterfactual_negatives(hard, 0.2, {int(c): E + j for j, c in enumerate(alt)}, seed=3,
                                            change="altered")
    assert np.array_equal(both.desc[swapped], hard.desc[swapped]) and ((both.desc >= E) & ~swapped).sum() > 100
    assert (both.label[both.desc >= E] == 0).all() and (both.clip[both.desc >= E] == anchor[both.desc >= E]).all()


@pytest.mark.unit
def test_span_frames_spread_over_consecutive_clips():
    from extlearn.data.spans import chain_length, grid_points, span_rows

    assert (grid_points(1) == np.arange(15)).all()  # one clip: its own frames
    assert (grid_points(3) == np.rint(np.linspace(0, 24, 15))).all() and grid_points(7)[-1] == 44
    prev = np.array([-1, 0, 1, -1, 3])  # clips 0-1-2 consecutive, 3-4 another run of two
    assert list(chain_length(prev, np.array([2, 4, 0]), 7)) == [3, 2, 1]
    assert (span_rows(prev, [2], [1])[0] == 2 * 15 + np.arange(15)).all()
    rows = span_rows(prev, [2, 4], [3, 2])
    for r, chain, k in ((rows[0], [0, 1, 2], 3), (rows[1], [3, 4], 2)):
        g = grid_points(k)  # grid point g: the latest clip that shows it, and its frame there
        m = np.minimum(g // 5, k - 1)
        assert (r == np.array(chain)[m] * 15 + g - 5 * m).all()
        assert r[0] == chain[0] * 15 and r[-1] == chain[-1] * 15 + 14  # from the first frame to the last
    with pytest.raises(ValueError, match="longer than its chain"):
        span_rows(prev, [4], [3])


def test_span_pairs_hold_the_anchor_when_true_and_never_reach_it_when_false(small_ds):
    ds = small_ds
    sampler = PairSampler(ds, "train", "same-room")
    pairs = sampler.sample_spans(3000, seed=2, most=7)
    again = sampler.sample_spans(3000, seed=2, most=7)
    assert all(np.array_equal(getattr(pairs, f), getattr(again, f)) for f in type(pairs).__dataclass_fields__)
    assert 0.45 < pairs.label.mean() < 0.55 and not pairs.match.any()
    start, traj = ds.clips["start_frame"].astype(np.int64), ds.clips["trajectory"]
    first, last = pairs.frames_at[:, 0] // 15, pairs.frames_at[:, -1] // 15
    assert (last == pairs.clip).all() and (pairs.frames_at[:, -1] % 15 == 14).all()
    k = (start[last] - start[first]) // 50 + 1
    assert (traj[first] == traj[last]).all() and k.max() >= 5 and (k > 1).mean() > 0.1
    for kk in np.unique(k):  # balanced length by length: a span's length does not tell its label
        if (k == kk).sum() >= 50:
            assert abs(pairs.label[k == kk].mean() - 0.5) < 0.1, kk
    assert all(ds.split[c] == "train" for c in np.unique(pairs.frames_at // 15))
    anchor = ds.desc_clip[pairs.desc]
    pos = pairs.label == 1
    assert (traj[anchor[pos]] == traj[last[pos]]).all()
    assert ((start[first] <= start[anchor]) & (start[anchor] <= start[last]))[pos].all()
    assert (last[pos] != anchor[pos]).mean() > 0.05  # done earlier in the episode so far
    same = ~pos & (traj[anchor] == traj[last])
    apart = (start[last] + 150 <= start[anchor]) | (start[first] >= start[anchor] + 150)
    assert same.sum() > 100 and apart[same].all()  # a false pair never shows the anchor's own section
    one = k == 1
    assert (pairs.frames_at[one] == pairs.clip[one, None] * 15 + np.arange(15)).all()
    joined = Pairs.join(sampler.sample(10, seed=0), pairs)
    assert joined.frames_at.shape == (3010, 15) and (joined.frames_at[:10] // 15 == joined.clip[:10, None]).all()
    with pytest.raises(ExtlearnError, match="learn scheme"):
        PairSampler(ds, "train", "learn").sample_spans(10)


@pytest.mark.parametrize("form", ["ds", "./ds", "deeper/still/ds", "absolute"])
def test_data_build_with_out_as_users_type_it(tmp_path, monkeypatch, capsys, form):
    """From a temporary current folder, ``--out`` as a one-part folder (its parent is "."), ``./NAME``,
    a deeper relative path or an absolute one: built, refused in one line the second time, replaced
    with --force, and nothing left beside it but its lock file (no partial or old folder)."""
    from pathlib import Path

    from extlearn.cli import main

    monkeypatch.chdir(tmp_path)
    out = str(tmp_path / "ds") if form == "absolute" else form
    argv = ["data", "build", "--demo", str(DEMO), "--out", out, "--explore", "10", "--explore-train", "0",
            "--demo-frames", "800"]
    assert main(argv) == 0
    card = (Path(out) / "dataset.json").read_bytes()
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists (force replaces it)" in err[0], err
    assert main([*argv, "--force"]) == 0 and load_dataset(out).card["counts"] == json.loads(card)["counts"]
    assert sorted(p.name for p in Path(out).parent.iterdir()) == [".ds.lock", "ds"]  # the lock: see exclusive()
