"""RAM fields change as expected under short scripted sequences in the real emulator."""

from conftest import step

from extlearn.game.emulator import ACTION_NAMES
from extlearn.game.ram import INVENTORY_BITS, RamState

RIGHT, LEFT, FIRE = ACTION_NAMES.index("RIGHT"), ACTION_NAMES.index("LEFT"), ACTION_NAMES.index("FIRE")


def state(ale) -> RamState:
    return RamState.from_ram(ale.getRAM())


def test_walking_changes_x_only(task_ale):
    ale = task_ale(11)  # room 8, top-right platform
    s0 = state(ale)
    step(ale, LEFT, 5)
    s1 = state(ale)
    assert (s1.room, s1.y) == (s0.room, s0.y)
    assert s1.x < s0.x - 10
    step(ale, RIGHT, 3)
    assert state(ale).x > s1.x


def test_walking_off_the_right_edge_enters_the_next_room(task_ale):
    ale = task_ale(1)  # room 0 at its right edge
    assert state(ale).room == 0
    step(ale, RIGHT, 2)
    s = state(ale)
    assert s.room == 1 and s.x < 20 and s.y == 235


def test_jumping_for_the_key_fills_inventory_clears_item_and_scores(task_ale):
    ale = task_ale(14)  # room 8, right under the key
    s0 = state(ale)
    assert s0.inventory == 0 and s0.room_item != 0
    step(ale, FIRE, 1)
    step(ale, 0, 20)
    s1 = state(ale)
    assert s1.items == ["key"] and s1.inventory & INVENTORY_BITS["key"]
    assert s1.room_item == 0  # RAM[49] drops to 0 when the room's item is taken
    assert s1.score == s0.score + 100
    assert s1.y == s0.y  # landed back on the platform


def test_falling_off_a_platform_costs_a_life(task_ale):
    ale = task_ale(11)
    s0 = state(ale)
    assert ale.lives() == s0.lives + 1
    for _ in range(100):
        step(ale, LEFT, 1)
        if state(ale).lives < s0.lives:
            break
    s1 = state(ale)
    assert s1.lives == s0.lives - 1 and ale.lives() == s1.lives + 1
    assert s1.y < s0.y  # it fell
