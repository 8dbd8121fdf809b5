"""A folder of small files as one zip archive: a pack's runs (``runs.zip``, one member each).

One file per pack, not one per run: on a filesystem of 4 KiB blocks a 2 KiB run costs 4 KiB, and
the results budget (tests/test_repository.py) counts blocks. Each member is compressed alone, so
one member is read without the others, and a member that did not change is the same bytes
inside the archive written again (git stores what changed). Written in one go, byte for byte
the same for the same members (sorted, no time stamps), atomically; read by exact member name
only (never extracted: no path in a member name is ever followed), every size capped.
"""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import atomic_path

MAX_ARCHIVE_BYTES = 256 * 2**20
_EPOCH = (1980, 1, 1, 0, 0, 0)  # zip's earliest date: no time stamp


def _open(path: Path, what: str) -> zipfile.ZipFile:
    try:
        st = path.stat()
    except OSError as e:
        raise ExtlearnError(f"{path}: unreadable ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ExtlearnError(f"{path}: not a regular file ({what})")
    if st.st_size > MAX_ARCHIVE_BYTES:
        raise ExtlearnError(f"{path}: {st.st_size:,} bytes; at most {MAX_ARCHIVE_BYTES:,} expected ({what})")
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise ExtlearnError(f"{path}: unreadable {what} (not a zip archive: {e})") from None


def member_names(path: str | Path, what: str) -> list[str]:
    """The archive's member names (none where it does not exist)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return []
    with _open(path, what) as z:
        return z.namelist()


def has_member(path: str | Path, name: str, what: str) -> bool:
    return name in member_names(path, what)


def read_member(path: str | Path, name: str, cap: int, what: str) -> bytes | None:
    """Member ``name``'s bytes, decompressed, at most ``cap`` of them (a member that claims less
    and holds more is refused too); None where the archive or the member is not there."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return None
    with _open(path, what) as z:
        try:
            info = z.getinfo(name)
        except KeyError:
            return None
        if info.file_size > cap:
            raise ExtlearnError(f"{path}: {name}: {info.file_size:,} bytes; at most {cap:,} expected ({what})")
        try:
            with z.open(info) as f:
                data = f.read(cap + 1)
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as e:
            raise ExtlearnError(f"{path}: {name}: unreadable, a damaged archive ({e}; {what})") from None
    if len(data) > cap:
        raise ExtlearnError(f"{path}: {name}: decompresses to more than {cap:,} bytes ({what})")
    return data


def write_archive(path: str | Path, members: dict[str, bytes]) -> None:
    """``path`` holding exactly ``members`` (bzip2, which packs these JSON records about a sixth
    smaller than gzip), the old archive replaced only once the new one is whole."""
    path = Path(path)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w") as z:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, _EPOCH)
            info.create_system, info.external_attr = 3, 0o644 << 16  # the same bytes on every system
            info.compress_type = zipfile.ZIP_BZIP2
            z.writestr(info, members[name], compresslevel=9)
