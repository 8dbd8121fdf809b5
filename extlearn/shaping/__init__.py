"""Language reward shaping: potentials from a trained alignment run, and wrappers that turn
them into r' = r_env + lambda * (gamma * phi_t - phi_{t-1}) for Gymnasium and SB3 agents."""

import importlib

# Where each public name lives. Loaded on first use (PEP 562), so that reading this package's
# option dataclasses (the CLI's parsers) does not load torch and SB3.
_HOME = {
    "CaptureClipScreens": "capture",
    "ExtLearnPotential": "potentials", "LearnPotential": "potentials", "RandomPotential": "potentials",
    "ZeroPotential": "potentials", "load_potential": "potentials", "REWARD_KINDS": "potentials",
    "LanguageShaping": "shaping", "LanguageShapingVector": "shaping", "VecLanguageShaping": "shaping",
    "ShapingConfig": "shaping", "AddShapingObservation": "shaping", "AddShapingObservationVector": "shaping",
    "VecAddShapingObservation": "shaping",
}  # fmt: skip

__all__ = list(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'extlearn.shaping' has no attribute {name!r}")
    return getattr(importlib.import_module(f"extlearn.shaping.{_HOME[name]}"), name)


def __dir__() -> list[str]:
    return sorted(__all__)
