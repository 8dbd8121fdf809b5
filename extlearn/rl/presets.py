"""PPO hyperparameter presets."""

from __future__ import annotations

from dataclasses import dataclass

from extlearn.common.errors import ExtlearnError


@dataclass(frozen=True)
class PPOPreset:
    name: str
    env_preset: str  # extlearn.game.env preset: how the agent sees and drives the game
    n_envs: int
    n_steps: int  # rollout length per env
    batch_size: int
    n_epochs: int
    learning_rate: float
    clip_range: float
    ent_coef: float
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    gamma: float = 0.99
    gae_lambda: float = 0.95


PPO_PRESETS = {
    # LEARN (rl-learn's rl/utils.py): 1 process, 64-step rollouts, 4 epochs, 8 minibatches,
    # lr 7e-4, clip 0.2, entropy 0.01, value 0.5, grad norm 0.5, gamma 0.99, no GAE (lambda 1).
    "learn": PPOPreset("learn", "learn", n_envs=1, n_steps=64, batch_size=8, n_epochs=4, learning_rate=7e-4,
                       clip_range=0.2, ent_coef=0.01, gae_lambda=1.0),
    # Several envs and larger minibatches: RL-Zoo's Atari PPO settings (8 envs x 128 steps,
    # 4 epochs, minibatch 256, lr 2.5e-4, clip 0.1), frame skip 4 and a 4-frame stack.
    "default": PPOPreset("default", "default", n_envs=8, n_steps=128, batch_size=256, n_epochs=4,
                         learning_rate=2.5e-4, clip_range=0.1, ent_coef=0.01),
    # "default" with 2 epochs per rollout instead of 4: the update is ~80% of a step's cost on
    # one CPU thread, so this runs 1.4-1.75x the steps/s (bench/ppo_speed.py). A candidate: it
    # replaces "default" for the grids only if the tuning tasks show no loss in success AUC.
    "fast": PPOPreset("fast", "default", n_envs=8, n_steps=128, batch_size=256, n_epochs=2,
                      learning_rate=2.5e-4, clip_range=0.1, ent_coef=0.01),
}


def get_ppo_preset(name: str) -> PPOPreset:
    try:
        return PPO_PRESETS[name]
    except KeyError:
        raise ExtlearnError(f"unknown PPO preset {name!r}: expected one of {', '.join(PPO_PRESETS)}") from None
