"""Potentials phi for language shaping, batched over environments.

Both read a trained alignment run (``extlearn align train``) and a fixed instruction:

* :class:`ExtLearnPotential` — Ext-LEARN on the latest window of 15 model frames, 10 emulator
  frames apart (the screens :class:`~extlearn.shaping.capture.CaptureClipScreens` hands out).
  Each captured frame is encoded once into a per-env ring buffer; the model runs only when a
  new frame enters the window (once per 10 emulator frames), for all changed envs in one batch.
* :class:`LearnPotential` — LEARN on the action-frequency vector of the episode so far
  (actions weighted by the emulator frames they were held, as the training clips count them).

``phi_scale``: ``"prob"`` gives phi = P(match); ``"learn"`` gives LEARN's phi = p_related -
p_unrelated = 2 P(match) - 1. The default is chosen by measurement (bench/potential_form.py; docs/shaping.md).
``floor`` (prob scale) makes phi a confident bonus: max(0, (p - floor) / (1 - floor)), 0 below
the floor (false positives hurt shaping more than false negatives). ``full_window``
(Ext-LEARN) keeps phi at 0 until the window holds 15 real frames. ``smooth`` (Ext-LEARN) takes
P(match) as the mean over the episode's last ``smooth`` windows: neighbouring windows differ by
noise as much as by progress (along random play of tasks 4 and 8 the window-to-window change
of phi is about 0.4 of phi's own spread), and PPO sees every change as reward.

``contrast`` (both): P(match) replaced by the instruction's probability against other texts on
the same input, ``contrast`` (K distractors of the task's room) or ``baseline`` (a generic text),
scored in the same model call (:mod:`extlearn.shaping.contrast`); smoothing, scale and floor then
apply to it as to P(match).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from extlearn.align.shipped import default_run
from extlearn.common.errors import ExtlearnError
from extlearn.data.spans import PER_STRIDE
from extlearn.game import ram as R
from extlearn.game.solutions import load_solution, replay_solution
from extlearn.game.tasks import get_task
from extlearn.kinds import (
    DEFAULT_BASELINE_TEXT,
    DEFAULT_CONTRAST_K,
    DEFAULT_PHI_SCALE,
    MAX_SMOOTH,
    MODEL_RUNTIMES,
    PHI_SCALES,
    REWARD_KINDS,
    reward_kind,
)
from extlearn.shaping.contrast import check_contrast, contrast_texts, match_probability
from extlearn.shaping.runtime import window_scorer


def _to_phi(p: np.ndarray, phi_scale: str, floor: float = 0.0) -> np.ndarray:
    if phi_scale == "learn":
        return 2.0 * p - 1.0
    return np.maximum(0.0, (p - floor) / (1.0 - floor)) if floor else p


def _check_floor(floor: float, phi_scale: str) -> float:
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not 0.0 <= floor < 1.0:
        raise ExtlearnError(f"phi floor must be a number in [0, 1), not {floor!r}")
    if floor and phi_scale != "prob":
        raise ExtlearnError(f"phi floor {floor} applies to the prob scale only, not {phi_scale!r}")
    return float(floor)


def _check_smooth(smooth: int) -> int:
    if isinstance(smooth, bool) or not isinstance(smooth, int) or not 1 <= smooth <= MAX_SMOOTH:
        raise ExtlearnError(f"phi smoothing must be a whole number of windows in 1..{MAX_SMOOTH}, not {smooth!r}")
    return smooth


def _check_phi_scale(phi_scale: str) -> str:
    if phi_scale not in PHI_SCALES:
        raise ExtlearnError(f"phi scale {phi_scale!r}: expected one of {', '.join(PHI_SCALES)}")
    return phi_scale


@dataclass(frozen=True)
class PotentialConfig:
    """What a potential may read besides its alignment run and instruction (each kind takes
    what it uses): ``phi_scale`` and ``floor`` turn a probability into phi; ``full_window`` and
    ``smooth`` concern Ext-LEARN's windows; ``seed`` the random control and the draw of
    distractors; ``task`` and ``ckpt_dir`` (LEARN's start states) the RAM oracles, which replay
    the task's solution; ``contrast``, ``contrast_k`` and ``baseline_text`` (the task's room for
    the distractors) the reward models' phi against other texts."""

    phi_scale: str = DEFAULT_PHI_SCALE
    floor: float = 0.0
    full_window: bool = False
    smooth: int = 1
    seed: int = 0
    task: int | None = None
    ckpt_dir: str | Path | None = None
    runtime: str = "torch"
    contrast: str = "none"
    contrast_k: int = DEFAULT_CONTRAST_K
    baseline_text: str = DEFAULT_BASELINE_TEXT

    def check(self) -> PotentialConfig:
        _check_floor(self.floor, _check_phi_scale(self.phi_scale))
        _check_smooth(self.smooth)
        check_contrast(self.contrast, self.contrast_k, self.baseline_text)
        if self.runtime not in MODEL_RUNTIMES:
            raise ExtlearnError(f"model runtime {self.runtime!r}: expected one of {', '.join(MODEL_RUNTIMES)}")
        return self

    def texts(self, instruction: str) -> list[str]:
        """What a reward model scores on each input: the instruction, then its contrast's texts."""
        room = None if self.task is None else get_task(self.task).start_room
        return contrast_texts(instruction, self.contrast, room, self.contrast_k, self.seed, self.baseline_text)


def _check_texts(contrast: str, instruction: str, texts: list[str] | None) -> tuple[str, list[str]]:
    """A reward model potential's contrast and the texts it scores (the instruction first)."""
    check_contrast(contrast)
    texts = [instruction] if texts is None and contrast == "none" else texts
    if not texts or texts[0] != instruction or (len(texts) == 1) != (contrast == "none"):
        raise ExtlearnError(f"phi_contrast {contrast}: expected the instruction then the contrast's texts, not "
                            f"{texts!r:.80}")
    return contrast, list(texts)


class LearnPotential:
    needs_screens = False

    @classmethod
    def create(cls, run, instruction: str, n_envs: int, cfg: PotentialConfig):
        return cls(run, instruction, n_envs, cfg.phi_scale, floor=cfg.floor, contrast=cfg.contrast,
                   texts=cfg.texts(instruction))

    def __init__(self, run, instruction: str, n_envs: int = 1, phi_scale: str = DEFAULT_PHI_SCALE, floor: float = 0.0,
                 contrast: str = "none", texts: list[str] | None = None):
        self.model, self.phi_scale, self.n_envs = run.model, _check_phi_scale(phi_scale), n_envs
        self.floor = _check_floor(floor, phi_scale)
        self.contrast, self.contrast_texts = _check_texts(contrast, instruction, texts)
        _, _, pooled = run.text_encoder().encode(self.contrast_texts)
        self.sentence = torch.from_numpy(pooled[:1])
        self.contrast_sentences = torch.from_numpy(pooled)  # (T, dim): the instruction, then its contrast's texts
        self.counts = np.zeros((n_envs, run.cfg["model_config"].get("n_actions", 18)), dtype=np.float32)
        self.phi = np.zeros(n_envs, dtype=np.float32)

    def reset(self, i: int) -> None:
        self.counts[i] = 0
        self.phi[i] = 0.0

    @torch.no_grad()
    def step(self, actions, infos: list[dict]) -> np.ndarray:
        for i, (a, info) in enumerate(zip(actions, infos, strict=True)):
            self.counts[i, int(a)] += info.get("frames", 1)
        freq = self.counts / np.maximum(self.counts.sum(1, keepdims=True), 1.0)
        self.phi[:] = _to_phi(self._match(freq), self.phi_scale, self.floor)
        return self.phi.copy()

    def _match(self, freq: np.ndarray) -> np.ndarray:
        """P(match) of every env's action frequencies (n_envs, actions) with the instruction (with a
        contrast: its probability against the contrast's texts, all T scored in one call)."""
        if self.contrast == "none":
            return torch.sigmoid(self.model(torch.from_numpy(freq), self.sentence.expand(self.n_envs, -1))).numpy()
        k = len(self.contrast_sentences)
        logits = self.model(torch.from_numpy(freq).repeat_interleave(k, 0),
                            self.contrast_sentences.repeat(self.n_envs, 1))
        return match_probability(logits.view(self.n_envs, k), self.contrast).numpy()


class ExtLearnPotential:
    needs_screens = True

    @classmethod
    def create(cls, run, instruction: str, n_envs: int, cfg: PotentialConfig):
        return cls(run, instruction, n_envs, cfg.phi_scale, floor=cfg.floor, full_window=cfg.full_window,
                   smooth=cfg.smooth, runtime=cfg.runtime, contrast=cfg.contrast, texts=cfg.texts(instruction))

    def __init__(self, run, instruction: str, n_envs: int = 1, phi_scale: str = DEFAULT_PHI_SCALE, floor: float = 0.0,
                 full_window: bool = False, smooth: int = 1, threads: int = 1, runtime: str = "torch",
                 contrast: str = "none", texts: list[str] | None = None):
        self.model, self.phi_scale, self.n_envs = run.model, _check_phi_scale(phi_scale), n_envs
        self.floor, self.full_window = _check_floor(floor, phi_scale), bool(full_window)
        self.recent = np.zeros((n_envs, _check_smooth(smooth)), dtype=np.float32)  # the last windows' P(match)
        self.scored = np.zeros(n_envs, dtype=np.int64)  # windows scored this episode
        self.image = run.image_features(threads)
        self.contrast, self.contrast_texts = _check_texts(contrast, instruction, texts)
        tokens, mask, _ = run.text_encoder().encode(self.contrast_texts)
        cfg = run.cfg
        with torch.no_grad():  # (T, width), once: the instruction, then its contrast's texts
            self.text = self.model.encode_text(torch.from_numpy(tokens), torch.from_numpy(mask))
        self.score = window_scorer(runtime, self.model, self.text, threads, self.contrast)
        self.window = int(cfg["model_config"]["n_frames"])
        # A model trained on spans (align train --span-pairs) reads the episode so far, up to its
        # longest span, as 15 frames spread over it; the others the latest 15 frames.
        tc = run.train_config
        self.span = PER_STRIDE * (tc.max_span - 1) + self.window if tc.span_pairs else self.window
        self.rows = np.zeros((n_envs, self.span, int(cfg["model_config"]["frame_dim"])), dtype=np.float32)
        self.count = np.zeros(n_envs, dtype=np.int64)
        self.phi = np.zeros(n_envs, dtype=np.float32)
        self.encoded = 0  # frames encoded so far (each by every encoder of the feature set)
        self.model_calls = 0

    def reset(self, i: int) -> None:
        self.count[i] = 0
        self.scored[i] = 0
        self.phi[i] = 0.0

    @torch.no_grad()
    def step(self, actions, infos: list[dict]) -> np.ndarray:
        owners, pairs = [], []
        for i, info in enumerate(infos):
            screens = info.get("clip_screens")
            if screens is None:
                raise ExtlearnError("ExtLearnPotential needs info['clip_screens']: wrap each env in CaptureClipScreens")
            owners += [i] * len(screens)
            pairs.extend(screens)
        if not owners:
            return self.phi.copy()
        # Rounded as the feature cache stores them, so the model sees what it was trained on.
        feats = self.image.encode_pairs(np.stack(pairs)).astype(np.float16).astype(np.float32)
        self.encoded += len(feats)
        for i, f in zip(owners, feats, strict=True):
            self.rows[i, :-1] = self.rows[i, 1:]
            self.rows[i, -1] = f
            self.count[i] += 1
        changed = sorted(set(owners))
        if self.full_window:  # no phi before the window is full: nothing repeated, nothing the model never saw
            changed = [i for i in changed if self.count[i] >= self.window]
        if changed:
            self.phi[changed] = _to_phi(self._smoothed(changed, self._match(changed)), self.phi_scale, self.floor)
        return self.phi.copy()

    def _smoothed(self, envs: list[int], p: np.ndarray) -> np.ndarray:
        if self.recent.shape[1] == 1:  # the latest window alone, bit for bit as before smoothing existed
            return p
        self.recent[envs, :-1] = self.recent[envs, 1:]
        self.recent[envs, -1] = p
        self.scored[envs] += 1
        n = np.minimum(self.scored[envs], self.recent.shape[1])
        cols = np.arange(self.recent.shape[1])
        use = cols[None, :] >= self.recent.shape[1] - n[:, None]  # this episode's windows only
        return (self.recent[envs] * use).sum(1) / n

    def _match(self, envs: list[int]) -> np.ndarray:
        self.model_calls += 1
        return self.score(self._windows(envs))

    def _windows(self, envs: list[int]) -> np.ndarray:
        """The window (len(envs), 15, frame_dim) each of ``envs`` reads now."""
        windows = self.rows[envs, -self.window :].copy()
        for k, i in enumerate(envs):  # a window not yet full: its oldest frame repeated (the player "waited")
            n = min(int(self.count[i]), self.span)
            if n < self.window:
                windows[k, : self.window - n] = windows[k, self.window - n]
            elif n > self.window:  # a span: 15 frames spread evenly over the last n, as in training
                windows[k] = self.rows[i, self.span - n + np.rint(np.linspace(0, n - 1, self.window)).astype(int)]
        return windows


class OracleProgressPotential:
    """A control, never a product reward: phi = the player's progress along the task's stored
    solution, read from RAM. The solution is replayed once (deterministic preset) into
    waypoints (room, x, y, goal condition met); phi is the index of the nearest waypoint with
    the player's room and condition (ties: the later one) over the solution's last index, 0 in
    a room the solution never enters. The condition (item collected, key held) keeps a player
    who walks back without the item from scoring the way back. What a reward model that knew
    the truth would give, at any sparsity the shaping form makes of it: the ceiling."""

    needs_screens = False
    milestones = 0  # > 0: phi rounded down to whole milestones of 1/milestones

    @classmethod
    def create(cls, run, instruction: str, n_envs: int, cfg: PotentialConfig):
        if cfg.task is None or cfg.ckpt_dir is None:
            raise ExtlearnError("the RAM oracle needs the task and LEARN's start states (task, ckpt_dir)")
        return cls(cfg.task, cfg.ckpt_dir, n_envs, cfg.phi_scale, cfg.floor)

    def __init__(self, task: int, ckpt_dir: str | Path, n_envs: int = 1, phi_scale: str = DEFAULT_PHI_SCALE,
                 floor: float = 0.0):
        self.task = get_task(task)
        self.n_envs, self.phi_scale, self.floor = n_envs, _check_phi_scale(phi_scale), _check_floor(floor, phi_scale)
        replay = replay_solution(self.task, load_solution(self.task.id), ckpt_dir)
        if not replay.success:
            raise ExtlearnError(f"task {self.task.id}: its stored solution does not reach the goal here; the oracle "
                                "needs one that does (`extlearn tasks verify`)")
        points: dict[tuple[int, bool], list[tuple[int, int, int]]] = {}
        for i, ram in enumerate(replay.rams):
            key = (int(ram[R.ROOM]), self.task.condition_met(ram))
            points.setdefault(key, []).append((int(ram[R.PLAYER_X]), int(ram[R.PLAYER_Y]), i))
        self.last = max(len(replay.rams) - 1, 1)
        self.points = {k: np.array(v, dtype=np.int64) for k, v in points.items()}
        self._memo: dict[tuple, float] = {}  # positions repeat: one lookup per distinct (room, met, x, y)

    def progress(self, room: int, met: bool, x: int, y: int) -> float:
        key = (room, met, x, y)
        if key not in self._memo:
            pts = self.points.get((room, met))
            if pts is None:
                self._memo[key] = 0.0
            else:
                d = (pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2
                self._memo[key] = float(pts[d == d.min(), 2].max()) / self.last
        return self._memo[key]

    def reset(self, i: int) -> None:
        pass

    def step(self, actions, infos: list[dict]) -> np.ndarray:
        phi = np.zeros(self.n_envs, dtype=np.float32)
        for i, info in enumerate(infos):
            if "room" not in info:
                raise ExtlearnError("the RAM oracle reads info['room'], ['x'], ['y'] and ['condition_met']: "
                                    "play the task through extlearn.game.make_env")
            phi[i] = self.progress(int(info["room"]), bool(info["condition_met"]), int(info["x"]), int(info["y"]))
        if self.milestones:
            phi = np.floor(phi * self.milestones + 1e-6) / self.milestones
        return _to_phi(phi, self.phi_scale, self.floor).astype(np.float32)


class OracleMilestonesPotential(OracleProgressPotential):
    """The oracle's progress cut into 4 milestones, each worth 1/4: a sparse truth."""

    milestones = 4


class ZeroPotential:
    """phi = 0: no language (ExtOnly), through the same wrappers so that records look alike."""

    needs_screens = False

    @classmethod
    def create(cls, run, instruction: str, n_envs: int, cfg: PotentialConfig):
        return cls(n_envs)

    def __init__(self, n_envs: int = 1):
        self.n_envs = n_envs

    def reset(self, i: int) -> None:
        pass

    def step(self, actions, infos: list[dict]) -> np.ndarray:
        return np.zeros(self.n_envs, dtype=np.float32)


class RandomPotential:
    """A control: phi drawn uniformly in [0, 1] at every step, independently of everything the
    agent does, then put through the same scale and floor as a model's P(match). It has the
    range and the noise of a language potential and none of its information: a language
    kind that does no better than this has learnt nothing from the words."""

    needs_screens = False

    @classmethod
    def create(cls, run, instruction: str, n_envs: int, cfg: PotentialConfig):
        return cls(n_envs, cfg.phi_scale, cfg.floor, cfg.seed)

    def __init__(self, n_envs: int = 1, phi_scale: str = DEFAULT_PHI_SCALE, floor: float = 0.0, seed: int = 0):
        self.n_envs, self.phi_scale = n_envs, _check_phi_scale(phi_scale)
        self.floor = _check_floor(floor, phi_scale)
        self.rng = np.random.default_rng(seed)

    def reset(self, i: int) -> None:
        pass

    def step(self, actions, infos: list[dict]) -> np.ndarray:
        return _to_phi(self.rng.random(self.n_envs, dtype=np.float32), self.phi_scale, self.floor).astype(np.float32)


# Each reward kind's potential (extlearn.kinds.KINDS, same order). A potential class has
# needs_screens, n_envs, reset(i), step(actions, infos) -> phi per env, and create(run,
# instruction, n_envs, cfg: PotentialConfig), taking what it uses (run: the kind's alignment run
# as an AlignmentRun, None for a kind without a model).
POTENTIALS = {"none": ZeroPotential, "random": RandomPotential, "learn": LearnPotential,
              "ext-learn": ExtLearnPotential, "oracle-progress": OracleProgressPotential,
              "oracle-milestones": OracleMilestonesPotential}
assert tuple(POTENTIALS) == REWARD_KINDS


def load_potential(kind: str, run_dir: str | Path | None, instruction: str, n_envs: int = 1,
                   phi_scale: str = DEFAULT_PHI_SCALE,
                   which: str = "best", floor: float = 0.0, full_window: bool = False, seed: int = 0,
                   smooth: int = 1, task: int | None = None, ckpt_dir: str | Path | None = None,
                   runtime: str = "torch", contrast: str = "none", contrast_k: int = DEFAULT_CONTRAST_K,
                   baseline_text: str = DEFAULT_BASELINE_TEXT):
    """The potential of reward kind ``kind`` (extlearn.kinds.KINDS); a kind with a model reads
    an alignment run of that model. The other settings are :class:`PotentialConfig`'s."""
    spec = reward_kind(kind)  # an unknown kind named first
    cfg = PotentialConfig(phi_scale, floor, full_window, smooth, seed, task, ckpt_dir, runtime, contrast, contrast_k,
                          baseline_text).check()
    if contrast != "none" and "phi_contrast" not in spec.reads:
        raise ExtlearnError(f"{contrast}: reward {kind} reads no reward model to contrast texts with",
                            setting="phi_contrast")
    if contrast != "none":
        cfg.texts(instruction)  # the distractors exist: refused before a model loads
    return POTENTIALS[kind].create(load_kind_run(kind, run_dir, which), instruction, n_envs, cfg)


def load_kind_run(kind: str, run_dir: str | Path | None, which: str = "best"):
    """The alignment run (an AlignmentRun) that reward kind ``kind`` reads: ``run_dir``, else the
    run that ships for it; None for a kind without a model (which then takes no ``run_dir``)."""
    from extlearn.align.run import AlignmentRun

    spec = reward_kind(kind)
    if not spec.model:
        if run_dir is not None:
            raise ExtlearnError(f"{run_dir}: reward {kind} reads no alignment run", setting="align_model")
        return None
    run_dir = run_dir if run_dir is not None else default_run(kind)
    if run_dir is None:
        raise ExtlearnError(f"reward {kind} needs an alignment run "
                            "(align_model: a run folder from `extlearn align train`; none ships for it)")
    run = AlignmentRun.load(run_dir, which)
    if run.kind.name != spec.model:
        raise ExtlearnError(f"{run_dir}: a {run.kind.name!r} alignment run, "
                            f"but reward {kind} needs a {spec.model!r} run")
    return run
