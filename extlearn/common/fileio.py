"""Atomic file writes: a reader (or a resumed run) sees the old file or the new one, never a
half-written one. One helper for every site that writes a file others rely on."""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import stat
import tempfile
import zlib
from pathlib import Path

import numpy as np
from numpy.lib import format as npy

from extlearn.common.errors import ExtlearnError, first_line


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


MAX_JSON_BYTES = 64 * 2**20  # a record, config or solution; the largest the project writes is well under 1 MB
MAX_RECORDS_BYTES = 256 * 2**20  # an episode-record file, decompressed (a 500k-step run's is about 5 MB)


def regular_file(path: Path, cap: int, what: str) -> os.stat_result | None:
    """``path``'s stat where it is a regular file (or a link to one) of at most ``cap`` bytes;
    None where nothing is there (a dangling link is refused)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            raise ExtlearnError(f"{path}: not a regular file ({what}; a dangling link)") from None
        return None
    except OSError as e:
        raise ExtlearnError(f"{path}: unreadable ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ExtlearnError(f"{path}: not a regular file ({what})")
    if st.st_size > cap:
        raise ExtlearnError(f"{path}: {st.st_size:,} bytes; at most {cap:,} expected ({what})")
    return st


def read_bounded(path: str | Path, cap: int, what: str) -> bytes:
    """The bytes of ``path``, a regular file of at most ``cap`` bytes (a link to /dev/zero, a
    FIFO or a huge file is one line, not a read until the kernel stops it); a ``.gz`` file is
    decompressed, and its decompressed size capped too."""
    path = Path(path)
    if regular_file(path, cap, what) is None:
        raise ExtlearnError(f"{path}: missing ({what})")
    try:
        with open(path, "rb") as f:
            data = f.read(cap + 1)
    except OSError as e:
        raise ExtlearnError(f"{path}: unreadable ({e.strerror or e})") from None
    if path.suffix != ".gz":
        return data
    d = zlib.decompressobj(wbits=31)  # gzip
    try:
        out = d.decompress(data, cap + 1)
    except zlib.error as e:
        raise ExtlearnError(f"{path}: unreadable {what} (not a gzip stream: {e})") from None
    if len(out) > cap or d.unconsumed_tail:
        raise ExtlearnError(f"{path}: decompresses to more than {cap:,} bytes ({what})")
    if not d.eof:
        raise ExtlearnError(f"{path}: unreadable {what} (a gzip stream cut short)")
    return out


def read_json(path: str | Path, what: str = "a JSON file", cap: int = MAX_JSON_BYTES):
    """The JSON object in ``path``; a missing, unreadable, oversized or damaged file, one that
    is not UTF-8 or nests too deep, or one that holds no object, is a one-line error."""
    return parse_json(read_bounded(Path(path), cap, what), path, what)


def parse_json(data: bytes, path, what: str = "a JSON file"):
    """``read_json`` of bytes already read (a member of an archive), ``path`` naming where from."""
    try:
        obj = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ExtlearnError(f"{path}: unreadable, not UTF-8 text ({what}): {e.reason} at byte {e.start}") from None
    except RecursionError:
        raise ExtlearnError(f"{path}: JSON nested too deep ({what})") from None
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
    path = Path(path)
    new_dirs = []  # the folders this call creates, deepest last
    for p in [path.parent, *path.parent.parents]:
        if p.exists() or p.is_symlink():
            break
        new_dirs.insert(0, p)
    new_lock = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise ExtlearnError(f"{what}: in use by another extlearn process (pid {holder}); "
                            "let it finish or stop it") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    except BaseException:  # a command that fails leaves no lock or empty folder of its own making
        if new_lock:
            with contextlib.suppress(OSError):
                path.unlink()
        for p in reversed(new_dirs):
            with contextlib.suppress(OSError):  # not empty: the work in it is kept
                p.rmdir()
        raise
    finally:
        os.close(fd)  # releases the lock


def damaged(path, error: BaseException, remedy: str):
    """The one-line error for a file we wrote atomically that no longer reads (so damaged from
    outside): what failed, and what to do."""
    why = type(error).__name__ + (f": {first_line(error, 120)}" if str(error).strip() else "")
    return ExtlearnError(f"{path}: damaged checkpoint ({why}); {remedy}")


_KINDS = {"int": "an integer", "number": "a finite number", "str": "a string", "dict": "an object", "list": "a list",
          "bool": "true or false"}


def check_record(record: dict, path, **kinds: str) -> dict:
    """Each named key of a record we wrote is there with a value of its kind (``int``, ``number``
    — finite, ``str``, ``dict``, ``list``, ``bool``); a file changed by hand or cut short is a
    one-line error naming the file and the key, not a KeyError later."""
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


def claim_folder(out: Path, what: str, ours=lambda folder: False, leftovers: tuple[str, ...] = (".lock",),
                 after: str = "choose another (nothing of it is touched)") -> None:
    """Refuse to write into a folder that is neither empty nor ``what``'s own: ``ours(out)``
    says whether it holds a ``what`` already, and names in ``leftovers`` (a lock, an earlier
    attempt's error file, the parts a killed run writes first) do not count as content. The one
    ownership check of every command that writes a folder."""
    out = Path(out)
    if out.is_dir() and not ours(out) and any(p.name not in leftovers for p in out.iterdir()):
        raise ExtlearnError(f"{out}: a folder that is not {what} and not empty; {after}", setting="out")


def check_output(path: str | Path, flag: str, folder: bool = False, inside: str | Path | None = None) -> Path:
    """An output path checked before any work is done, so that an hour's search or build is
    not lost on the final write: not a dangling link, not under a file, in a folder this
    process may write to, and (``inside``) not inside the input it is made from. ``folder``:
    the path is a folder to create or fill (an existing file there is refused)."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise ExtlearnError(f"{path}: a link that leads nowhere (dangling, or a loop); give a real path", setting=flag)
    if path.exists() and folder != path.is_dir():
        raise ExtlearnError(f"{path}: {'a file, not a folder' if folder else 'a folder, not a file'}", setting=flag)
    if inside is not None:
        src = Path(inside).resolve()
        if path.resolve() == src or src in path.resolve().parents:
            raise ExtlearnError(f"{path}: inside its own input {inside}; write it elsewhere", setting=flag)
    probe = path if folder and path.is_dir() else path.parent
    while not probe.exists():  # the nearest folder that exists: the rest will be created in it
        if probe.is_symlink():
            raise ExtlearnError(f"{probe}: a dangling link on the way to {path}", setting=flag)
        probe = probe.parent
    if not probe.is_dir():
        raise ExtlearnError(f"{path}: under {probe}, which is a file, not a folder", setting=flag)
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ExtlearnError(f"{path}: {probe} is not writable", setting=flag)
    return path


MAX_NPY_BYTES = 64 * 2**30  # an array file extlearn reads (a data set's RAM trace, a feature cache)


def _array_text(dtype, shape: tuple) -> str:
    """``a 1-d uint8 array``, ``uint8 of shape (6, 150)``; ``N``: any length on that axis."""
    if all(n is None for n in shape):
        return f"a {len(shape)}-d {dtype} array"
    axes = ", ".join("N" if n is None else str(n) for n in shape)
    return f"{dtype} of shape ({axes}{',' if len(shape) == 1 else ''})"


def read_npy(path: str | Path, what: str, dtype, shape: tuple, cap: int = MAX_NPY_BYTES, mmap_mode: str | None = None):
    """The array in the ``.npy`` file ``path``, its header read and checked before any byte of
    data is allocated or mapped: a regular file of at most ``cap`` bytes (so a read allocates at
    most that), a format numpy writes, of ``dtype`` (never an object array: nothing is unpickled)
    and ``shape`` (``None``: any length on that axis), holding exactly the data bytes its header
    declares (a header that claims 10 GB of a 1 kB file is one line, not a MemoryError).
    ``mmap_mode`` as ``np.load``'s. The one reader of every ``.npy`` file: start states, data
    sets, feature caches."""
    path = Path(path)
    st = regular_file(path, cap, what)
    if st is None:
        raise ExtlearnError(f"{path}: missing ({what})")
    want = np.dtype(dtype)
    try:
        with open(path, "rb") as f:
            version = npy.read_magic(f)
            if version == (1, 0):
                found, _, got = npy.read_array_header_1_0(f)
            elif version == (2, 0):
                found, _, got = npy.read_array_header_2_0(f)
            else:
                raise ValueError(f"format version {version[0]}.{version[1]}, not one extlearn writes")
            offset = f.tell()
    except (ValueError, OSError, EOFError) as e:
        raise ExtlearnError(f"{path}: not a readable .npy array ({what}: {first_line(e, 120)})") from None
    if got.hasobject:
        raise ExtlearnError(f"{path}: not a readable .npy array ({what}: an object array, which only a pickle "
                            "reads; refused)")
    fits = len(found) == len(shape) and all(n is None or m == n for m, n in zip(found, shape, strict=True))
    if got != want or not fits:
        raise ExtlearnError(f"{path}: expected {_array_text(want, shape)}, found {got} of shape {tuple(found)} "
                            f"({what})")
    declared = math.prod(found) * got.itemsize
    if offset + declared != st.st_size:
        raise ExtlearnError(f"{path}: its header declares {declared:,} bytes of data, the file holds "
                            f"{st.st_size - offset:,} (a truncated or foreign array; {what})")
    try:
        return np.load(path, mmap_mode=mmap_mode, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ExtlearnError(f"{path}: not a readable .npy array ({what}: {first_line(e, 120)})") from None
