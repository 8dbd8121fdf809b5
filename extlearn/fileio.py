"""Atomic file writes: a reader (or a resumed run) sees the old file or the new one, never a
half-written one. One helper for every site that writes a file others rely on."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | Path, mode: int = 0o644):
    """Yields a temporary path beside ``path`` to write to; renamed onto ``path`` when the
    block ends without an exception, removed otherwise. The name is unique per process and
    call, so two writers never share a temporary file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)  # mkstemp makes it private
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_json(path: str | Path, what: str = "a JSON file"):
    """The JSON object in ``path``; a missing, unreadable or damaged file, or one that holds
    no object, is a one-line error."""
    import json

    from extlearn.errors import ExtlearnError

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ExtlearnError(f"{path}: missing ({what})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ExtlearnError(f"{path}: unreadable ({getattr(e, 'strerror', None) or e})") from None
    try:
        obj = json.loads(text)
    except ValueError as e:
        raise ExtlearnError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(obj, dict):
        raise ExtlearnError(f"{path}: expected a JSON object ({what}), not {type(obj).__name__}")
    return obj
