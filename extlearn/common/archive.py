"""A folder of small files as one zip archive: a pack's runs (``runs.zip``, one member each).

One file per pack, not one per run: on a filesystem of 4 KiB blocks a 2 KiB run costs 4 KiB, and
the results budget (tests/test_repository.py) counts blocks. Each member is a bzip2 stream of its
own, kept in the zip as it is (stored, not zip-compressed): one member is read without the others,
a member that did not change is the same bytes when the archive is written again, and the
decompression is ours, capped (zipfile's own bzip2 reader decompresses a chunk without a limit).
Written in one go, byte for byte the same for the same members (sorted, no time stamps),
atomically; read by exact member name only (never extracted: no path in a member name is ever
followed).
"""

from __future__ import annotations

import bz2
import functools
import zipfile
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import atomic_path, regular_file

MAX_ARCHIVE_BYTES = 256 * 2**20
SUFFIX = ".bz2"  # each member's name: the file it holds, compressed
_EPOCH = (1980, 1, 1, 0, 0, 0)  # zip's earliest date: no time stamp
# what a damaged or foreign zip can raise on opening or reading
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, NotImplementedError,
               RuntimeError)


def _version(path: Path, what: str) -> tuple | None:
    """The archive's identity on disk (None: not there); a link to a device, a FIFO or a huge file
    is refused."""
    st = regular_file(path, MAX_ARCHIVE_BYTES, what)
    return None if st is None else (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)


# Readers ask for one run's result, config and records one after the other: the archive's index
# and the last members read are kept while the file on disk is the same (device, inode, time, size).
@functools.lru_cache(maxsize=16)
def _index(path: str, version: tuple, what: str) -> dict[str, zipfile.ZipInfo]:
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except _ZIP_ERRORS as e:
        raise ExtlearnError(f"{path}: unreadable {what} (not a zip archive: {e})") from None
    for info in infos:
        if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 1 or not info.filename.endswith(SUFFIX):
            raise ExtlearnError(f"{path}: {info.filename!r:.80}: expected a stored bzip2 stream, <name>{SUFFIX} "
                                f"({what}; written by another tool?)")
    seen = set()
    for info in infos:  # never "the later one wins": a second member of one name is another tool's
        if info.filename in seen:
            raise ExtlearnError(f"{path}: {info.filename!r:.80}: in the archive twice (a damaged or foreign "
                                f"archive; {what})")
        seen.add(info.filename)
    return {i.filename[:-len(SUFFIX)]: i for i in infos}


@functools.lru_cache(maxsize=8)
def _member(path: str, version: tuple, name: str, cap: int, what: str) -> bytes | None:
    info = _index(path, version, what).get(name)
    if info is None:
        return None
    if info.compress_size > cap:
        raise ExtlearnError(f"{path}: {info.filename}: {info.compress_size:,} bytes; at most {cap:,} expected ({what})")
    try:
        with zipfile.ZipFile(path) as z:
            raw = z.read(info)  # stored: the bytes as they are on disk, CRC checked
    except _ZIP_ERRORS as e:
        raise ExtlearnError(f"{path}: {info.filename}: unreadable, a damaged archive ({e}; {what})") from None
    d = bz2.BZ2Decompressor()
    try:
        data = d.decompress(raw, max_length=cap + 1)
    except (OSError, EOFError, ValueError) as e:
        raise ExtlearnError(f"{path}: {info.filename}: unreadable, not a bzip2 stream ({e}; {what})") from None
    if len(data) > cap:
        raise ExtlearnError(f"{path}: {info.filename}: decompresses to more than {cap:,} bytes ({what})")
    if not d.eof:
        raise ExtlearnError(f"{path}: {info.filename}: unreadable, a bzip2 stream cut short ({what})")
    return data


def member_names(path: str | Path, what: str) -> list[str]:
    """The names of the files the archive holds (none where it does not exist)."""
    path = Path(path)
    version = _version(path, what)
    return [] if version is None else list(_index(str(path), version, what))


def read_member(path: str | Path, name: str, cap: int, what: str) -> bytes | None:
    """File ``name``'s bytes, at most ``cap`` of them; None where the archive or the file is not
    there."""
    path = Path(path)
    version = _version(path, what)
    return None if version is None else _member(str(path), version, name, cap, what)


def write_archive(path: str | Path, members: dict[str, bytes]) -> None:
    """``path`` holding exactly ``members`` (name: bytes), each a bzip2 stream, the old archive
    replaced only once the new one is whole."""
    path = Path(path)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w") as z:
        for name in sorted(members):
            info = zipfile.ZipInfo(name + SUFFIX, _EPOCH)
            info.create_system, info.external_attr = 3, 0o644 << 16  # the same bytes on every system
            z.writestr(info, bz2.compress(members[name], 9), compress_type=zipfile.ZIP_STORED)
