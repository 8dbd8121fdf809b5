"""Language reward shaping: potentials from a trained alignment run, and wrappers that turn
them into r' = r_env + lambda * (gamma * phi_t - phi_{t-1}) for Gymnasium and SB3 agents."""

from extlearn.shaping.capture import CaptureClipScreens
from extlearn.shaping.potentials import (
                                        REWARD_KINDS,
                                        ExtLearnPotential,
                                        LearnPotential,
                                        RandomPotential,
                                        ZeroPotential,
                                        load_potential,
)
from extlearn.shaping.shaping import LanguageShaping, LanguageShapingVector, ShapingConfig, VecLanguageShaping

__all__ = [
    "CaptureClipScreens", "ExtLearnPotential", "LearnPotential", "RandomPotential", "ZeroPotential", "load_potential",
    "REWARD_KINDS",
    "LanguageShaping", "LanguageShapingVector", "VecLanguageShaping", "ShapingConfig",
]  # fmt: skip
