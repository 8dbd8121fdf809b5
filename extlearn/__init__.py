"""extlearn: natural-language instructions as reward shaping for reinforcement learning."""

__version__ = "0.1.0"
