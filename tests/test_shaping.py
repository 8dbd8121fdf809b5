"""Language shaping: frame capture, potentials, the three wrappers, bad input."""

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
from conftest import phi_along

from extlearn.common.errors import ExtlearnError
from extlearn.data.clip import ClipPlayer
from extlearn.game.env import get_preset, make_env
from extlearn.game.tasks import get_task, start_ram
from extlearn.shaping import (
    CaptureClipScreens,
    LanguageShaping,
    LanguageShapingVector,
    ShapingConfig,
    VecLanguageShaping,
    load_potential,
)

TEXT = "climb down the ladder"
DET = get_preset("learn", deterministic=True)  # frame skip 4, no sticky actions, 9 set-up NOOPs


def test_captured_screens_are_the_training_clip_frames(ckpt_dir):
    """The pairs handed out are the screens a training clip starting at the reset shows at
    its model frames (after frames 1, 11, ... and 5 later), bit for bit."""
    env = CaptureClipScreens(make_env(4, ckpt_dir, DET))
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    per_frame, pairs = [0] * (4 * DET.noops), []
    for _ in range(30):
        a = int(rng.choice([0, 1, 2]))  # NOOP, jump, up: the player survives 30 steps
        _, _, term, trunc, info = env.step(a)
        per_frame += [a] * info["frames"]
        pairs += info["clip_screens"]
        assert term is False
    assert info["emulator_frames"] == len(per_frame) == 4 * 39
    idx = tuple(range(0, len(per_frame), 10))
    want = ClipPlayer().play(start_ram(get_task(4), ckpt_dir), per_frame, sorted(set(idx) | {i + 5 for i in idx}))
    assert len(pairs) == len(idx) == 16
    for k, pair in enumerate(pairs):
        np.testing.assert_array_equal(pair[0], want[2 * k])
        np.testing.assert_array_equal(pair[1], want[2 * k + 1])


def test_wrapper_passes_gymnasium_env_checker(tiny_runs, ckpt_dir):
    from gymnasium.utils.env_checker import check_env

    pot = load_potential("ext-learn", tiny_runs["ext-learn"], TEXT)
    # (the close check rebuilds the env from its registry spec; these are built by make_env)
    check_env(LanguageShaping(make_env(4, ckpt_dir, "learn"), pot), skip_render_check=True, skip_close_check=True)


def test_sb3_checker_on_learn_shaping(tiny_runs, ckpt_dir):
    from stable_baselines3.common.env_checker import check_env

    pot = load_potential("learn", tiny_runs["learn"], TEXT)
    check_env(LanguageShaping(make_env(6, ckpt_dir, "learn"), pot), warn=False)


@pytest.mark.parametrize("kind", ["ext-learn", "learn", "random", "oracle-progress"])
@pytest.mark.parametrize("shaping", ["potential", "kept"])
def test_shaping_telescopes(tiny_runs, ckpt_dir, kind, shaping):
    """sum_t gamma^(t-1) F_t = lam * (gamma^T phi_T - phi_0), phi_0 = 0, and each step's
    reward is the env reward plus F_t."""
    lam, gamma = 0.7, 0.95
    pot = load_potential(kind, tiny_runs.get(kind), TEXT, task=4, ckpt_dir=ckpt_dir)
    env = LanguageShaping(make_env(4, ckpt_dir, DET), pot, ShapingConfig(lam, gamma, shaping))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    phis, terms, prev = [], [], 0.0
    for _ in range(1000):
        _, r, term, trunc, info = env.step(int(rng.integers(0, 18)))
        assert r == pytest.approx(info["env_reward"] + info["lang_reward"])
        assert info["lang_reward"] == pytest.approx(lam * (gamma * info["phi"] - prev))
        prev = info["phi"]
        phis.append(info["phi"])
        terms.append(info["lang_reward"])
        if term or trunc:
            break
    assert term, "a random episode in task 4 ends by losing a life"
    T = len(terms)
    assert (phis[-1] == 0.0) == (shaping == "potential")
    assert len(set(np.round(phis, 6))) > 2, "phi changes along the episode"
    discounted = sum(gamma**t * f for t, f in enumerate(terms))
    assert discounted == pytest.approx(lam * gamma**T * phis[-1], abs=1e-9)
    ep = info["episode_returns"]
    assert ep["length"] == T and ep["language"] == pytest.approx(sum(terms)) and ep["success"] is False


def _play_single(pot, ckpt_dir, actions):
    return phi_along(pot, ckpt_dir, actions, DET)


def test_vector_wrappers_batch_to_the_single_env_values(tiny_runs, ckpt_dir):
    """Two envs stepped together (SB3 VecEnv and Gymnasium vector) give each the phi the
    single-env wrapper gives it, and each captured frame is encoded once."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    rng = np.random.default_rng(3)
    acts = rng.integers(0, 18, size=(2, 40))
    want = [_play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT), ckpt_dir, a) for a in acts]
    n = min(len(w) for w in want)

    pot = load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, n_envs=2)
    venv = VecLanguageShaping(DummyVecEnv([lambda: CaptureClipScreens(make_env(4, ckpt_dir, DET))] * 2), pot)
    venv.seed(0)
    venv.reset()
    got = []
    for k in range(n):
        _, _, _, infos = venv.step(acts[:, k])
        got.append([d["phi"] for d in infos])
    np.testing.assert_allclose(np.array(got).T, [w[:n] for w in want], atol=1e-5)
    frames = 4 * (DET.noops + n)
    assert pot.encoded == 2 * ((frames - 6) // 10 + 1)  # one encoding per 10 emulator frames per env
    assert pot.model_calls <= n  # the model runs only on steps where a window changed

    pot = load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, n_envs=2)
    genv = LanguageShapingVector(gym.vector.SyncVectorEnv([lambda: CaptureClipScreens(make_env(4, ckpt_dir, DET))] * 2),
                                 pot)
    genv.reset(seed=0)
    got = []
    for k in range(n):
        *_, infos = genv.step(acts[:, k])
        got.append(infos["phi"])
    np.testing.assert_allclose(np.array(got).T, [w[:n] for w in want], atol=1e-5)


def test_bad_input_is_a_clear_error(tiny_runs, tmp_path):
    with pytest.raises(ExtlearnError, match="lam must be a number, not '0.5'"):
        ShapingConfig(lam="0.5")
    with pytest.raises(ExtlearnError, match="lam must be a finite number"):
        ShapingConfig(lam=float("nan"))
    with pytest.raises(ExtlearnError, match="needs a 'learn' run"):
        load_potential("learn", tiny_runs["ext-learn"], TEXT)
    with pytest.raises(ExtlearnError, match="needs an alignment run"):
        load_potential("learn", None, TEXT)  # ext-learn's model ships; LEARN's does not
    with pytest.raises(ExtlearnError, match="reward kind 'lang'"):
        load_potential("lang", tiny_runs["ext-learn"], TEXT)
    other = tmp_path / "other"
    other.mkdir()
    cfg = json.loads((tiny_runs["ext-learn"] / "config.json").read_text())
    cfg["train_config"]["image_encoder"] = "resnet-50"
    (other / "config.json").write_text(json.dumps(cfg))
    (other / "best.safetensors").write_bytes((tiny_runs["ext-learn"] / "best.safetensors").read_bytes())
    with pytest.raises(ExtlearnError, match="image encoder 'resnet-50': unknown"):
        load_potential("ext-learn", other, TEXT)
    cfg["train_config"]["image_encoder"] = "efficientnet-lite0-grid"
    (other / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ExtlearnError, match="install the weights it was trained with"):
        load_potential("ext-learn", other, TEXT)


def test_potential_forms(tiny_runs, ckpt_dir):
    acts = [3] * 30
    p = _play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, phi_scale="prob"), ckpt_dir, acts)
    q = _play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, phi_scale="learn"), ckpt_dir, acts)
    np.testing.assert_allclose(2 * np.array(p) - 1, q, atol=1e-6)
    assert all(0 <= x <= 1 for x in p)


def test_confident_floor_and_full_window(tiny_runs, ckpt_dir):
    """phi_floor maps P(match) to max(0, (p - floor) / (1 - floor)); full_window keeps phi at 0
    until 15 real frames are in the window and then gives the same phi as without it."""
    acts = [3] * 60  # frame skip 2-4 in the deterministic preset: more than 150 emulator frames
    p = np.array(_play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT), ckpt_dir, acts))
    floor = float(np.median(p))
    f = np.array(_play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, floor=floor), ckpt_dir, acts))
    np.testing.assert_allclose(f, np.maximum(0, (p - floor) / (1 - floor)), atol=1e-6)
    assert (f == 0).any() and (f > 0).any()
    pot = load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, full_window=True)
    w = np.array(_play_single(pot, ckpt_dir, acts))
    full = int(np.argmax(w != 0))
    assert full > 0 and (w[:full] == 0).all() and pot.count[0] >= 15
    np.testing.assert_allclose(w[full:], p[full:], atol=1e-6)  # the same model on the same full windows
    with pytest.raises(ExtlearnError, match="prob scale only"):
        load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, phi_scale="learn", floor=0.5)
    with pytest.raises(ExtlearnError, match=r"in \[0, 1\)"):
        load_potential("learn", tiny_runs["learn"], TEXT, floor=1.0)


def test_smoothed_phi_is_the_mean_of_the_last_windows(tiny_runs, ckpt_dir):
    """phi_smooth = 3: at each new window, phi is the mean P(match) of this episode's last 3
    windows (fewer at the start); phi_smooth = 1 is the latest window alone, as without it.
    After a reset the mean starts again from the episode's first window."""
    acts = [3] * 60
    p = np.array(_play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT), ckpt_dir, acts))
    one = np.array(_play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, smooth=1), ckpt_dir, acts))
    assert np.array_equal(one, p)
    pot = load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, smooth=3)
    s = np.array(_play_single(pot, ckpt_dir, acts))
    windows = [i for i in range(len(p)) if i == 0 or p[i] != p[i - 1]]  # steps where a new window was scored
    assert len(windows) > 10
    for k, i in enumerate(windows):
        want = np.mean([p[j] for j in windows[max(0, k - 2) : k + 1]])
        assert abs(s[i] - want) < 1e-5, (k, s[i], want)
    assert np.abs(np.diff(s)).sum() < np.abs(np.diff(p)).sum()  # a smoother phi
    again = np.array(_play_single(pot, ckpt_dir, acts))  # the same potential, a new episode
    np.testing.assert_allclose(again, s, atol=1e-6)
    for bad in (0, 65, 2.5, True):
        with pytest.raises(ExtlearnError, match="phi smoothing"):
            load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, smooth=bad)


def test_random_control_potential():
    """The control kind: uniform phi of the model's range, the same stream for the same seed,
    through the same form and floor; it needs no alignment run."""
    a = load_potential("random", None, "", n_envs=4, seed=3)
    b = load_potential("random", None, "", n_envs=4, seed=3)
    xs = np.array([a.step([0] * 4, [{}] * 4) for _ in range(500)])
    np.testing.assert_array_equal(xs, [b.step([0] * 4, [{}] * 4) for _ in range(500)])
    assert xs.shape == (500, 4) and 0 <= xs.min() < 0.01 and 0.99 < xs.max() <= 1 and abs(xs.mean() - 0.5) < 0.02
    assert not np.array_equal(xs[0], load_potential("random", None, "", n_envs=4, seed=4).step([0] * 4, [{}] * 4))
    learn = load_potential("random", None, "", n_envs=4, phi_scale="learn", seed=3).step([0] * 4, [{}] * 4)
    np.testing.assert_allclose(learn, 2 * xs[0] - 1, atol=1e-6)
    floored = load_potential("random", None, "", n_envs=4, floor=0.5, seed=3).step([0] * 4, [{}] * 4)
    np.testing.assert_allclose(floored, np.maximum(0, (xs[0] - 0.5) / 0.5), atol=1e-6)


@pytest.mark.unit
def test_lam_fades_with_successes_and_is_constant_within_an_episode():
    """lam_fade: an episode begun after n successful episodes is shaped with
    lam * max(0, 1 - n / fade), the same weight on every step of it (so its terms telescope)."""
    from extlearn.shaping.shaping import _Shaper

    lam, gamma, fade = 0.5, 0.9, 3
    shaper = _Shaper(load_potential("random", None, "", n_envs=2, seed=1), ShapingConfig(lam, gamma, fade=fade))
    for i in range(2):
        shaper.reset(i)
    prev = np.zeros(2)
    weights: list[list[float]] = [[], []]  # per env, the weight seen on each step of its episode
    seen = []  # (successes when the episode began, its weights)
    began = [0, 0]
    rng = np.random.default_rng(0)
    count = 0
    for _ in range(400):
        end = rng.random(2) < 0.1
        infos = [{"success": bool(e and rng.random() < 0.5)} for e in end]
        lang = shaper.step(np.zeros(2), end, np.zeros(2, bool), [0, 0], infos)  # env reward 0: all language
        for i in range(2):  # the shaper counts an env's success before the next env's episode begins
            step = gamma * infos[i]["phi"] - prev[i]  # phi is already 0 at a terminal step
            if abs(step) > 1e-3:
                weights[i].append(lang[i] / step)
            prev[i] = infos[i]["phi"]
            if end[i]:
                count += infos[i]["success"]
                seen.append((began[i], weights[i]))
                weights[i], began[i], prev[i] = [], count, 0.0
    assert shaper.successes == count > fade
    for n, ws in seen:
        assert np.allclose(ws, lam * max(0.0, 1.0 - n / fade)), (n, ws[:3])
    began_at = {n for n, ws in seen if ws}
    assert {0, 1, 2} <= began_at and max(began_at) >= fade  # fading, then faded out (weight 0)
    assert _Shaper(load_potential("random", None, "", n_envs=1), ShapingConfig(lam)).episode_lam() == lam
    with pytest.raises(ExtlearnError, match="fade -1: expected a whole number of successful episodes"):
        ShapingConfig(fade=-1)


def _assert_pinned_and_small(folder, digest):
    """A model that ships: its weights are the pinned model, stored float16 (a small file)."""
    from extlearn.align.checkpoint import model_digest

    assert model_digest(folder) == digest, "the shipped weights are not the pinned model"
    assert (folder / "best.safetensors").stat().st_size <= 2 * 2**20


def test_the_shipped_ext_learn_model_is_the_default(ckpt_dir):
    """The default Ext-LEARN model ships inside the package, its digest pinned: a run, a grid
    and a potential that name no model read it (and name it by content, as any other)."""
    from extlearn.align.shipped import SHIPPED, default_run
    from extlearn.rl.args import TrainArgs

    folder, digest = SHIPPED["ext-learn"]
    _assert_pinned_and_small(folder, digest)
    assert default_run("learn") is None
    args = TrainArgs(task=4, out="r", reward="ext-learn")
    assert args.align_model == str(folder) and args.identity()["align_model"] == digest
    pot = load_potential("ext-learn", None, TEXT)
    phi = phi_along(pot, ckpt_dir, [0] * 40, "learn")
    assert len(phi) == 40 and all(0.0 <= p <= 1.0 for p in phi) and len(set(phi)) > 1


def test_reward_model_3_ships_beside_the_default_and_is_not_it():
    """Reward model 3 (results/align-v3) ships as float16 for the grids that name it; its digest
    is pinned, and it is not what a run that names no model reads."""
    from extlearn.align.shipped import MODEL_3, SHIPPED, default_run

    folder, digest = MODEL_3
    _assert_pinned_and_small(folder, digest)
    assert digest != SHIPPED["ext-learn"][1] and default_run("ext-learn") != str(folder)


def _isotonic_copy(run, out):
    """A copy of ``run`` with an isotonic calibration written by hand (as ``align calibrate
    --method isotonic`` writes one)."""
    from extlearn.align.checkpoint import model_digest

    shutil.copytree(run, out)
    (out / "calibration.json").write_text(json.dumps({
        "version": 1, "method": "isotonic", "knots": [-0.5, 0.0, 0.3], "values": [-2.0, 0.1, 0.9],
        "fit_to": model_digest(run, calibrated=False)}))
    return out


def test_onnx_runtime_scores_as_torch_does_and_makes_another_run(tiny_runs, ckpt_dir, tmp_path):
    """model_runtime = onnx: the same network through onnxruntime gives the same phi to float
    rounding (checked on a tiny run and on the shipped model, one env and two batched), and a
    run that uses it is another run; torch, the default, leaves every run id as it was."""
    from extlearn.rl.args import TrainArgs

    rng = np.random.default_rng(5)
    acts = rng.integers(0, 18, size=60)
    calibrated = _isotonic_copy(tiny_runs["ext-learn"], tmp_path / "iso")  # a map after the head exports too
    for run in (tiny_runs["ext-learn"], calibrated, None):
        p = _play_single(load_potential("ext-learn", run, TEXT), ckpt_dir, acts)
        q = _play_single(load_potential("ext-learn", run, TEXT, runtime="onnx"), ckpt_dir, acts)
        assert len(set(p)) > 5
        np.testing.assert_allclose(q, p, rtol=0, atol=2e-6)
    pot = load_potential("ext-learn", None, TEXT, n_envs=2, runtime="onnx")
    windows = np.random.default_rng(0).normal(size=(3, 15, pot.rows.shape[2])).astype(np.float32)
    torch_pot = load_potential("ext-learn", None, TEXT)
    np.testing.assert_allclose(pot.score(windows), torch_pot.score(windows), rtol=0, atol=2e-6)
    base = TrainArgs(task=4, out="r", reward="ext-learn").identity()
    onnx = TrainArgs(task=4, out="r", reward="ext-learn", model_runtime="onnx").identity()
    assert "model_runtime" not in base and onnx == {**base, "model_runtime": "onnx"}
    assert "model_runtime" not in TrainArgs(task=4, out="r", reward="learn", model_runtime="onnx").identity()
    with pytest.raises(ExtlearnError, match="model runtime 'tf'"):
        load_potential("ext-learn", tiny_runs["ext-learn"], TEXT, runtime="tf")


def test_a_span_model_reads_the_episode_so_far(tiny_runs, ckpt_dir, tmp_path):
    """A model trained on spans (align train --span-pairs) gets, once more than 15 frames are in,
    15 frames spread evenly over the episode so far (up to its longest span), as its training
    spans were drawn; until then the latest window, as any model (the same phi as without spans)."""
    import shutil

    run = tmp_path / "span"
    shutil.copytree(tiny_runs["ext-learn"], run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["train_config"].update(span_pairs=0.25, max_span=3)
    (run / "config.json").write_text(json.dumps(cfg))
    pot = load_potential("ext-learn", run, TEXT)
    assert pot.span == 25 and load_potential("ext-learn", tiny_runs["ext-learn"], TEXT).span == 15
    seen, real = [], pot.score

    def spy(windows):
        seen.append((windows.copy(), int(pot.count[0]), pot.rows[0].copy()))
        return real(windows)

    pot.score = spy
    acts = [3] * 120
    phi = _play_single(pot, ckpt_dir, acts)
    assert max(n for _, n, _ in seen) > 25
    for w, n, rows in seen:
        n = min(n, 25)
        if n > 15:
            np.testing.assert_array_equal(w[0], rows[25 - n + np.rint(np.linspace(0, n - 1, 15)).astype(int)])
        else:
            np.testing.assert_array_equal(w[0][15 - n :], rows[25 - n :])
    sliding = _play_single(load_potential("ext-learn", tiny_runs["ext-learn"], TEXT), ckpt_dir, acts)
    full = next(i for i, (_, n, _) in enumerate(seen) if n > 15)  # the model call where the span first spreads
    steps = [i for i in range(len(phi)) if i == 0 or sliding[i] != sliding[i - 1]]
    assert phi[: steps[full]] == sliding[: steps[full]] and phi != sliding
    from extlearn.align.checkpoint import model_digest

    assert model_digest(run) != model_digest(tiny_runs["ext-learn"])  # the same weights, another potential
