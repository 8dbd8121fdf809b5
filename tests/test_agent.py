"""The agent locator (pixels only; RAM checks it) and the agent-centric encoders, on real
emulator screens."""

import numpy as np
import pytest

from extlearn.data.clip import ClipPlayer
from extlearn.encoders.agent import CROP, crops
from extlearn.encoders.features import ImageFeatures
from extlearn.encoders.locator import HEAD, PLAY_TOP, locate, ram_position
from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.tasks import get_task, start_ram


def _walk(ckpt_dir, task: int, action: int, frames: int):
    """Screens and RAM after each frame of holding ``action`` from a task's start."""
    ale = make_ale()
    ale.reset_game()
    write_ram(ale, start_ram(get_task(task), ckpt_dir))
    screens, rams = [], []
    for _ in range(frames):
        ale.act(action)
        screens.append(ale.getScreenRGB())
        rams.append(ale.getRAM().copy())
    return np.stack(screens), rams


@pytest.mark.parametrize("task,action", [(6, 4), (11, 1), (4, 5), (15, 3)])  # LEFT, FIRE (jump), DOWN, RIGHT
def test_locator_agrees_with_ram(ckpt_dir, task, action):
    screens, rams = _walk(ckpt_dir, task, action, 120)
    later = np.concatenate([screens[45:], np.repeat(screens[-1:], 5, 0)])
    where = locate(screens[40:], later)
    truth = np.array([ram_position(r) for r in rams[40:]])
    seen = where[:, 2] == 1.0
    assert seen.mean() > 0.9
    err = np.abs(where[seen, :2] - truth[seen]).max(1)
    assert (err <= 3).mean() > 0.95, np.percentile(err, [50, 90, 99])


def test_batched_centroids_are_each_screens_own(ckpt_dir):
    """The locator finds every screen's centroid in one pass over the batch; each row must be
    the very float the per-screen mean of the head pixels gives (a run's phi depends on it)."""
    screens, _ = _walk(ckpt_dir, 6, 4, 120)
    where = locate(screens)
    for i, screen in enumerate(screens):
        ys, xs = np.nonzero(np.all(screen[PLAY_TOP:] == HEAD, axis=2))
        want = [xs.mean(), ys.mean() + PLAY_TOP, 1.0] if len(xs) >= 2 else [0.0, 0.0, 0.0]
        assert where[i].tolist() == np.array(want, dtype=np.float32).tolist(), i
        assert locate(screen).tolist() == where[i].tolist()


def test_not_visible_and_fallback(ckpt_dir):
    screens, rams = _walk(ckpt_dir, 6, 4, 60)
    black = np.zeros_like(screens[:1])
    assert locate(black)[0].tolist() == [0.0, 0.0, 0.0]
    hidden = screens[50].copy()  # his head painted out: the colour rule cannot see him ...
    hidden[np.all(hidden == HEAD, axis=2)] = 0
    assert locate(hidden)[2] == 0.0
    guess = locate(hidden[None], screens[55][None])[0]  # ... the moving blob can
    x, y = ram_position(rams[50])
    assert guess[2] == 0.5 and abs(guess[0] - x) < 12 and abs(guess[1] - y) < 20


def test_crops_centre_the_player(ckpt_dir):
    screens, _ = _walk(ckpt_dir, 6, 4, 50)
    where = locate(screens)
    patch = crops(screens, where)
    assert patch.shape == (50, CROP, CROP, 3)
    ys, xs = np.nonzero(np.all(patch[-1] == HEAD, axis=2))
    assert abs(xs.mean() - CROP / 2) <= 1.5 and abs(ys.mean() - CROP / 2) <= 1.5
    assert not crops(screens[:1], np.zeros((1, 3))).any()  # not visible: an all-black patch
    assert where[:, 1].min() > PLAY_TOP


def test_agent_encoders_see_the_player_move(ckpt_dir):
    """Walking left towards the skulls (task 6, before he reaches them): the track says left
    and level; the combined encoder equals its three parts side by side."""
    screens, _ = _walk(ckpt_dir, 6, 4, 50)
    idx = range(0, 35, 5)
    track = ImageFeatures("agent-track").encode_at(screens, idx)
    assert track.shape == (7, 6) and (track[:, 2] < 0).all() and (np.abs(track[:, 3]) < 0.2).all()
    assert (track[:, 4:] == 1).all()
    both = ImageFeatures("agent").encode_at(screens, idx)
    parts = ImageFeatures("agent-crop,agent-crop-motion,agent-track").encode_at(screens, idx)
    np.testing.assert_allclose(both, parts, rtol=1e-5, atol=1e-5)
    assert both.shape[1] == 1280 + 1280 + 6


def test_agent_features_regenerate_from_a_clip(ckpt_dir):
    """What the feature cache stores for a clip equals on-the-fly encoding of its screens."""
    from extlearn.encoders.cache import clip_frames
    from extlearn.encoders.registry import make_image_encoder

    ram = start_ram(get_task(6), ckpt_dir)
    actions = np.full(150, 4, np.uint8)
    enc = make_image_encoder("agent")
    player = ClipPlayer()
    cached = enc.encode(clip_frames(player, enc, ram, actions))
    fly = ImageFeatures("agent").encode_at(player.play(ram, actions, tuple(range(150))), range(0, 150, 10))
    np.testing.assert_allclose(cached, fly, rtol=1e-5, atol=1e-5)


def test_crop_memo_changes_no_bit(ckpt_dir):
    """The crop encoder's memo: onnxruntime's features of an image do not depend on its batch
    (what makes the memo exact), the memo's output equals the network's bit for bit, repeats
    (in a batch and across calls) are encoded once, and it holds at most its size."""
    from extlearn.encoders.image import OnnxLite0

    screens, _ = _walk(ckpt_dir, 6, 0, 40)  # NOOP: he stands, so crops repeat
    patch = crops(screens, locate(screens))
    patch = np.concatenate([patch, np.zeros_like(patch[:3])])  # three "hidden player" crops
    plain = OnnxLite0(1, size=(CROP, CROP))
    whole = plain.encode(patch)
    one_by_one = np.concatenate([plain.encode(p[None]) for p in patch])
    assert np.array_equal(whole, one_by_one)
    memo = OnnxLite0(1, size=(CROP, CROP), memo=4)
    first = memo.encode(patch[:20])
    assert np.array_equal(first, whole[:20])
    distinct = len({p.tobytes() for p in patch[:20]})
    assert distinct < 20 and memo.memo.misses == distinct and memo.memo.hits == 20 - distinct
    again = memo.encode(patch)
    assert np.array_equal(again, whole) and len(memo.memo.rows) <= 4
    with pytest.raises(ValueError, match="memo size"):
        OnnxLite0(1, size=(CROP, CROP), memo=-1)
