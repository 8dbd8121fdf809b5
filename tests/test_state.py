"""Old serialized states: every task starts where the table says; damaged files give clear errors."""

import numpy as np
import pytest

from extlearn.common.errors import ExtlearnError
from extlearn.game.ram import RamState
from extlearn.game.state import load_state_file, ram_from_serialized
from extlearn.game.tasks import TASKS, start_ram


@pytest.mark.parametrize("task_id", list(TASKS))
def test_start_state_matches_table(task_ale, ckpt_dir, task_id):
    task = TASKS[task_id]
    raw = RamState.from_ram(start_ram(task, ckpt_dir))
    assert (raw.room, raw.x, raw.y) == (task.start_room, *task.start_xy)
    played = RamState.from_ram(task_ale(task_id).getRAM())  # and still there after the set-up NOOPs
    assert played.room == task.start_room
    assert abs(played.x - task.start_xy[0]) <= 2 and abs(played.y - task.start_xy[1]) <= 2
    assert played.lives == 5


def test_only_task_15_starts_with_the_key(ckpt_dir):
    for task in TASKS.values():
        has_key = bool(RamState.from_ram(start_ram(task, ckpt_dir)).inventory & 0x02)
        assert has_key == (task.id == 15)


def test_truncated_npy_is_refused(tmp_path, ckpt_dir):
    blob = (ckpt_dir / "ckpt-4-5.npy").read_bytes()
    bad = tmp_path / "ckpt-4-5.npy"
    bad.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ExtlearnError, match="ckpt-4-5.npy"):
        load_state_file(bad)


def test_state_without_ram_block_is_refused(tmp_path):
    bad = tmp_path / "x.npy"
    np.save(bad, np.zeros(1037, dtype=np.uint8))
    with pytest.raises(ExtlearnError, match="no M6532 tag"):
        load_state_file(bad)


def test_ram_block_cut_short_is_refused():
    with pytest.raises(ExtlearnError, match="truncated"):
        ram_from_serialized(b"xxM6532" + b"\x80\x00\x00\x00" * 10, source="s")


def test_wrong_array_type_is_refused(tmp_path):
    bad = tmp_path / "x.npy"
    np.save(bad, np.zeros((4, 4), dtype=np.float32))
    with pytest.raises(ExtlearnError, match="1-d uint8"):
        load_state_file(bad)


def test_object_array_is_not_unpickled(tmp_path):
    bad = tmp_path / "x.npy"
    np.save(bad, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ExtlearnError, match="not a readable .npy"):
        load_state_file(bad)


def test_missing_directory_and_file(tmp_path):
    with pytest.raises(ExtlearnError, match="not a directory"):
        start_ram(TASKS[1], tmp_path / "nope")
    with pytest.raises(ExtlearnError, match="ckpt-1-2.npy"):
        start_ram(TASKS[1], tmp_path)


def test_state_from_the_wrong_room_is_refused(tmp_path, ckpt_dir):
    (tmp_path / "ckpt-1-2.npy").write_bytes((ckpt_dir / "ckpt-6.npy").read_bytes())
    with pytest.raises(ExtlearnError, match="room 3"):
        start_ram(TASKS[1], tmp_path)
