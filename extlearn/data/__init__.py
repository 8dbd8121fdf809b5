"""Clips of play with instructions: the human demo, exploration, the narrator, pairs, storage."""

import hashlib
from pathlib import Path

# The distractors' table that ships (extlearn.data.room_texts writes and reads it); here, light, so that
# a run's identity names its content without loading the narrator.
ROOM_TEXTS = Path(__file__).with_name("room_texts.json")


def table_digest(path: str | Path = ROOM_TEXTS) -> str:
    """What a room-texts table holds, as a run's identity names it (``sha256:`` + 16 hex digits)."""
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
