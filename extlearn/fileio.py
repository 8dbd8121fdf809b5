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


@contextlib.contextmanager
def exclusive(path: str | Path, what: str):
    """Holds an exclusive lock on the lock file ``path`` (created if need be) for the block: one
    writer per run, data set or grid folder. A second one gets a one-line error naming the
    holder's pid, at once (no waiting). The lock dies with its process, so a killed writer
    never leaves a folder locked."""
    import fcntl

    from extlearn.errors import ExtlearnError

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise ExtlearnError(f"{what}: in use by another extlearn process (pid {holder}); let it finish or stop it") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def damaged(path, error: BaseException, remedy: str):
    """The one-line error for a file we wrote atomically that no longer reads (so damaged from
    outside): what failed, and what to do."""
    from extlearn.errors import ExtlearnError, first_line

    why = type(error).__name__ + (f": {first_line(error, 120)}" if str(error).strip() else "")
    return ExtlearnError(f"{path}: damaged checkpoint ({why}); {remedy}")


_KINDS = {"int": "an integer", "number": "a finite number", "str": "a string", "dict": "an object", "list": "a list",
          "bool": "true or false"}


def check_record(record: dict, path, **kinds: str) -> dict:
    """Each named key of a record we wrote is there with a value of its kind (``int``, ``number``
    — finite, ``str``, ``dict``, ``list``, ``bool``); a file changed by hand or cut short is a
    one-line error naming the file and the key, not a KeyError later."""
    import math

    from extlearn.errors import ExtlearnError

    for key, kind in kinds.items():
        if key not in record:
            raise ExtlearnError(f"{path}: no {key!r} (a damaged or foreign file)")
        v = record[key]
        ok = {"int": isinstance(v, int) and not isinstance(v, bool),
              "number": isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
              "str": isinstance(v, str), "dict": isinstance(v, dict), "list": isinstance(v, list),
              "bool": isinstance(v, bool)}[kind]
        if not ok:
            raise ExtlearnError(f"{path}: {key} = {v!r:.60}: expected {_KINDS[kind]}")
    return record
