"""Shared fixtures: the public reference data, read from ../shared/data (or $EXTLEARN_SHARED_DATA)."""

import os
from pathlib import Path

import pytest

from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.tasks import get_task, start_ram

SHARED = Path(os.environ.get("EXTLEARN_SHARED_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data"))


@pytest.fixture(scope="session")
def learn_dir() -> Path:
    path = SHARED / "learn"
    if not (path / "game_state_ckpts").is_dir():
        pytest.fail(f"reference data not found at {path} (set EXTLEARN_SHARED_DATA to the shared/data folder)")
    return path


@pytest.fixture(scope="session")
def ckpt_dir(learn_dir) -> Path:
    return learn_dir / "game_state_ckpts"


@pytest.fixture
def task_ale(ckpt_dir):
    """A raw emulator at a task's start, after the deterministic set-up (9 NOOP steps of 4 frames)."""

    def make(task_id: int):
        ale = make_ale()
        ale.reset_game()
        write_ram(ale, start_ram(get_task(task_id), ckpt_dir))
        for _ in range(36):
            ale.act(0)
        return ale

    return make


def step(ale, action: int, n: int = 1, frames: int = 4):
    for _ in range(n * frames):
        ale.act(action)


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """Alignment run folders, as ``extlearn align train`` writes them, of an untrained tiny
    Ext-LEARN (on the real default encoders) and an untrained LEARN: the shaping machinery
    is tested on real encoders and models, not on the quality of their answers."""
    import json

    import torch

    from extlearn.align.checkpoint import run_config, save_weights
    from extlearn.align.train import TrainConfig
    from extlearn.encoders.features import ImageFeatures
    from extlearn.encoders.registry import DEFAULT_IMAGE_FEATURES, make_text_encoder
    from extlearn.models import MODELS

    torch.manual_seed(0)
    image = ImageFeatures(DEFAULT_IMAGE_FEATURES)
    text = make_text_encoder("minilm")
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for kind, cfg_kw in (("ext-learn", {"frame_dim": sum(e.dim for e in image.encoders), "width": 16, "heads": 2}),
                         ("learn", {"width": 16})):
        cfg = MODELS[kind].config(**cfg_kw)
        folder = root / kind
        folder.mkdir()
        conf = run_config(kind, cfg, TrainConfig(model=kind), image.name if kind == "ext-learn" else "none", text.name,
                          {"path": "none"})
        (folder / "config.json").write_text(json.dumps(conf))
        save_weights(MODELS[kind].model(cfg).eval(), folder / "best.safetensors")
        out[kind] = folder
    return out


def phi_along(pot, ckpt_dir, actions, preset, task: int = 4) -> list:
    """phi after each action of one shaped env of ``task`` under ``preset``, until its episode ends."""
    from extlearn.game.env import make_env
    from extlearn.shaping import LanguageShaping

    env = LanguageShaping(make_env(task, ckpt_dir, preset), pot)
    env.reset(seed=0)
    out = []
    for a in actions:
        *_, term, trunc, info = env.step(int(a))
        out.append(info["phi"])
        if term or trunc:
            break
    return out
