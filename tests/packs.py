"""Committed packs changed by hand: a packed run is member ``<id>.json`` of its pack's runs.zip."""

import json
from pathlib import Path

from extlearn.common.archive import member_names, read_member, write_archive
from extlearn.rl.records import archive_path, member_name


def members(archive: Path) -> dict[str, bytes]:
    return {n: read_member(archive, n, 2**28, "a test's pack") for n in member_names(archive, "a test's pack")}


def read_packed(folder: Path) -> dict:
    """The packed run of ``PACK/runs/<id>`` as stored (``step`` as differences)."""
    return json.loads(members(archive_path(folder))[member_name(folder)])


def rewrite_packed(folder: Path, change) -> None:
    """The packed run of ``PACK/runs/<id>`` replaced by ``change(stored object)``."""
    archive = archive_path(folder)
    held = members(archive)
    held[member_name(folder)] = json.dumps(change(json.loads(held[member_name(folder)]))).encode()
    write_archive(archive, held)


def run_ids(pack: Path) -> list[str]:
    return sorted(n.removesuffix(".json") for n in members(Path(pack) / "runs.zip"))
