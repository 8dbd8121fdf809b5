"""From a clip's RAM trace to instructions a person might write.

Two steps, each checkable on its own: :func:`events` reads what happened from the RAM (walks,
climbs, jumps, falls, pick-ups, doors, room changes, deaths) in temporal order, and
:func:`describe` words a list of events with the variety of crowd-sourced text (synonyms,
clause joining, dropped words, case, the odd misspelling). Nothing here looks at pixels;
the few facts the RAM does not hold (where the ropes hang, which rooms have which enemy)
are tables measured on the human demo.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, replace

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.game import ram as R
from extlearn.game.ram import RamState

NARRATOR_VERSION = 2  # 2: the spider, the laser gates


def check_version(ds, what: str) -> None:
    """``ds`` (a data set) was narrated by this narrator: else ``what`` (texts narrated afresh from
    its RAM, events read for targets) would word other events than its descriptions."""
    if ds.card["narrator_version"] != NARRATOR_VERSION:
        raise ExtlearnError(f"{ds.path}: narrated by narrator version {ds.card['narrator_version']}, this one is "
                            f"{NARRATOR_VERSION}: {what} would word other events than its own descriptions; rebuild "
                            "the data set (extlearn data build)")


CLIMB_POSES = frozenset({16, 20, 24, 28, 32, 36, 40, 44})  # RAM[52] while on a ladder or rope
FIRE_ACTIONS = frozenset({1, 10, 11, 12, 13, 14, 15, 16, 17})

# Rope x positions per room (level layout repeats across levels), measured from demo frames:
# a rope is a 1-2 px wide line where the player climbs, a ladder 16 px wide.
ROPES = {1: (111,), 5: (38, 124), 8: (77,), 14: (68, 85)}
# Enemies per room (demo screens of level 1). The moving enemy's x is RAM[47] (rolling skulls,
# and room 4's spider: 29-72 over the demo's room-4 clips; in room 13 RAM[47] never moves in
# the demo, so no spider is narrated there); snakes stand still.
MOVING_ENEMY_ROOMS = {1: "skull", 2: "skulls", 3: "skulls", 5: "skull", 18: "skull", 4: "spider"}
SNAKES = {9: (17, 50), 11: (42, 107), 22: (32,)}
# Laser gates: columns of colour (101, 111, 228) between rows 54 and 93 that blink (drawn on
# 73% of frames), measured on the demo's clips of rooms 0, 7 and 12; as (first, last) pixel
# x of each gate. The player passes one when his centre (pixel x = RAM x + 2.5) crosses it
# on the top floor.
LASER_GATES = {0: ((16, 47), (112, 143)), 7: ((16, 47), (112, 143)), 12: ((36, 71), (88, 123))}
LASER_FLOOR_Y = 220  # RAM y at and above which the player is on the gates' floor (235 there)
NEAR = 16  # px: an enemy this close to the jump counts as jumped over

# Inventory bits and what a person would call them.
ITEM_NAMES = {0x80: "torch", 0x40: "sword", 0x20: "sword", 0x10: "key", 0x08: "key", 0x04: "key", 0x02: "key",
              0x01: "amulet"}
KEY_BITS = 0x1E

MIN_WALK = 8  # px of net horizontal movement for a walk to be worth saying
MIN_CLIMB = 6  # px of vertical movement on a ladder or rope
MIN_FALL = 12


@dataclass(frozen=True)
class Event:
    kind: str  # walk | climb | jump | fall | pickup | door | laser | room | die | idle
    start: int  # first frame (action index) of the event in the clip
    end: int
    direction: str | None = None  # left | right | up | down
    obj: str | None = None  # ladder | rope | item name | enemy name
    count: int = 1  # jumps in a row

    def key(self) -> tuple:
        return (self.kind, self.direction, self.obj)


def _rope_or_ladder(room: int, x: int) -> str:
    return "rope" if any(abs(x - rx) <= 4 for rx in ROPES.get(room, ())) else "ladder"


def _enemy_near(ram: np.ndarray) -> str | None:
    room, x = int(ram[R.ROOM]), int(ram[R.PLAYER_X])
    if room in MOVING_ENEMY_ROOMS and abs(int(ram[R.SKULL_X]) - x) <= NEAR:
        return MOVING_ENEMY_ROOMS[room].rstrip("s")
    if any(abs(sx - x) <= NEAR for sx in SNAKES.get(room, ())):
        return "snake"
    return None


@dataclass(frozen=True)
class _Track:
    """A clip's RAM read once: per frame (len(actions) + 1 rows) the player's room, place, pose,
    lives, inventory, room item and objects."""

    rams: np.ndarray
    actions: np.ndarray

    def __post_init__(self):
        r = self.rams
        cols = {"room": R.ROOM, "x": R.PLAYER_X, "y": R.PLAYER_Y, "pose": R.POSE, "lives": R.LIVES,
                "inv": R.INVENTORY, "item": R.ROOM_ITEM, "objects": R.OBJECTS}
        for name, col in cols.items():
            object.__setattr__(self, name, r[:, col].astype(int))
        object.__setattr__(self, "climbing", np.isin(self.pose, list(CLIMB_POSES)))

    @property
    def T(self) -> int:
        return len(self.actions)


def _jumps(k: _Track) -> tuple[list[Event], np.ndarray]:
    """FIRE on the ground followed by a rise; and the frames spent in the air."""
    T, y, x, room, climbing = k.T, k.y, k.x, k.room, k.climbing
    out, airborne = [], np.zeros(T + 1, dtype=bool)
    t = 0
    while t < T:
        if (int(k.actions[t]) in FIRE_ACTIONS and not climbing[t] and y[min(t + 8, T)] - y[t] >= 3
                and room[min(t + 8, T)] == room[t]):
            base, end = y[t], t + 1
            while (end < T and end - t < 40 and not (y[end] <= base and end - t > 6) and room[end] == room[t]
                   and not climbing[end]):
                end += 1
            airborne[t : end + 1] = True
            enemy = _enemy_near(k.rams[t]) or _enemy_near(k.rams[min((t + end) // 2, T)])
            dx = x[end] - x[t]
            out.append(Event("jump", t, end, ("right" if dx > 0 else "left") if abs(dx) >= MIN_WALK else None, enemy))
            t = end
        else:
            t += 1
    return out, airborne


def _climbs(k: _Track) -> list[Event]:
    """Runs of climbing poses with enough vertical movement."""
    T, y, x, room, climbing = k.T, k.y, k.x, k.room, k.climbing
    out, t = [], 0
    while t <= T:
        if climbing[t]:
            s = t
            while t + 1 <= T and climbing[t + 1] and room[t + 1] == room[s] and abs(y[t + 1] - y[t]) < 20:
                t += 1
            dy = y[t] - y[s]
            if abs(dy) >= MIN_CLIMB:
                out.append(Event("climb", s, t, "up" if dy > 0 else "down", _rope_or_ladder(room[s], x[s])))
        t += 1
    return out


def _falls(k: _Track, airborne: np.ndarray) -> list[Event]:
    """Descending off the ground (not climbing, not in a jump)."""
    T, y, room, climbing = k.T, k.y, k.room, k.climbing
    out, t = [], 1
    while t <= T:
        if (not climbing[t] and not airborne[t] and 0 < y[t - 1] - y[t] < 20 and room[t] == room[t - 1]
                and room[t - 1] == room[max(t - 2, 0)]):
            s = t - 1
            while (t + 1 <= T and not climbing[t + 1] and 0 <= y[t] - y[t + 1] < 20 and room[t + 1] == room[s]
                   and not airborne[t + 1]):
                t += 1
            if y[s] - y[t] >= MIN_FALL:
                out.append(Event("fall", s, t, "down"))
        t += 1
    return out


def _walks(k: _Track) -> list[Event]:
    """Horizontal movement on the ground or in the air, split where the direction flips."""
    T, x, room, climbing = k.T, k.x, k.room, k.climbing
    out, t = [], 0
    while t < T:
        dx = x[t + 1] - x[t]
        if dx != 0 and abs(dx) < 20 and not climbing[t + 1] and room[t + 1] == room[t]:
            sign, s, net = np.sign(dx), t, 0
            while (t < T and room[t + 1] == room[s] and not climbing[t + 1] and np.sign(x[t + 1] - x[t]) in (0, sign)
                   and abs(x[t + 1] - x[t]) < 20):
                net += x[t + 1] - x[t]
                t += 1
            if abs(net) >= MIN_WALK:
                out.append(Event("walk", s, t, "right" if sign > 0 else "left"))
        else:
            t += 1
    return out


def _lasers(k: _Track) -> list[Event]:
    """Laser gates passed: the centre goes from one side of a gate to the other on its floor,
    in the same room, without a room change between."""
    T, x, y, room, lives = k.T, k.x, k.y, k.room, k.lives
    out = []
    for lo, hi in LASER_GATES.get(int(room[0]), ()):
        side, since = 0, 0
        for t in range(T + 1):
            if (room[t] != room[0] or y[t] < LASER_FLOOR_Y or lives[t] != lives[since]
                    or (t and abs(x[t] - x[t - 1]) >= 20)):
                side, since = 0, t  # off the floor, a lost life or a respawn: start again
                continue
            px = x[t] + 2.5
            now = -1 if px < lo else 1 if px > hi else None
            if now is None:
                continue
            if side and now != side:
                out.append(Event("laser", since, t, "right" if now > side else "left"))
            if now != side:
                since = t
            side = now
    return out


def _room_change(k: _Track, t: int) -> Event | None:
    """Leaving the room between frames t and t + 1 (the position is updated a frame after the
    room number); None for a flicker at the edge and the way back from one."""
    T, x, y, room = k.T, k.x, k.y, k.room
    u = min(t + 2, T)
    if room[u] != room[t + 1]:
        return None  # left and came straight back: a flicker at the edge, nothing to say
    if room[max(t - 3, 0)] == room[u] and t >= 3:
        return None  # the way back from such a flicker
    if abs(x[u] - x[t]) > 100:
        return Event("room", t, t + 1, "right" if x[u] < x[t] else "left")
    return Event("room", t, t + 1, "down" if y[u] > y[t] else "up")


def _instants(k: _Track) -> list[Event]:
    """Room changes, pickups, doors opened, deaths: between two frames."""
    T, inv, item, objects, lives, rams = k.T, k.inv, k.item, k.objects, k.lives, k.rams
    out = []
    for t in range(T):
        if k.room[t + 1] != k.room[t]:
            if (e := _room_change(k, t)) is not None:
                out.append(e)
            continue
        gained = inv[t + 1] & ~inv[t]
        lost = inv[t] & ~inv[t + 1]
        if gained:
            out.append(Event("pickup", t, t + 1, None, ITEM_NAMES[_top_bit(gained)]))
        elif item[t] != 0 and item[t + 1] == 0 and not _inventory_gain_near(inv, t, 16) and (
            RamState.from_ram(rams[min(t + 8, T)]).score > RamState.from_ram(rams[max(t - 16, 0)]).score
        ):  # the item's flag and the score change a few frames apart, in either order
            out.append(Event("pickup", t, t + 1, None, "jewel"))
        if lost & KEY_BITS and objects[t + 1] != objects[t]:
            out.append(Event("door", t, t + 1))
        if lives[t + 1] < lives[t]:
            out.append(Event("die", t, t + 1))
    return out


def events(rams: np.ndarray, actions: np.ndarray) -> list[Event]:
    """Events of a clip, in order. ``rams[t]`` is the RAM before action ``t``; len(actions)+1 rows.
    One detector per kind of event; ties in time keep the detectors' order."""
    k = _Track(np.asarray(rams), actions)
    jumps, airborne = _jumps(k)
    out = jumps + _climbs(k) + _falls(k, airborne) + _walks(k) + _lasers(k) + _instants(k)
    out.sort(key=lambda e: (e.start, e.end))
    deaths = [e for e in out if e.kind == "die"]
    if deaths:  # after a death the player reappears elsewhere: nothing later is the player's doing
        out = [e for e in out if e.start < deaths[0].start] + [deaths[0]]
    out = _merge(out)
    if not out:  # nothing moved enough to mention
        out = [Event("idle", 0, k.T)]
    return out


def _inventory_gain_near(inv: np.ndarray, t: int, k: int) -> bool:
    """An item went into the inventory within k frames of t (then the room item was that, not a jewel)."""
    lo, hi = max(t - k, 0), min(t + k, len(inv) - 1)
    return bool(np.any(inv[lo + 1 : hi + 1] & ~inv[lo:hi]))


def _top_bit(v: int) -> int:
    return 1 << (int(v).bit_length() - 1)


def _merge(evs: list[Event]) -> list[Event]:
    """Join repeats of the same thing (walk right, jump, walk right -> walk right, jump)."""
    out: list[Event] = []
    for e in evs:
        same = [i for i in range(max(0, len(out) - 2), len(out)) if out[i].key() == e.key()]
        if same and e.kind in ("walk", "climb") and all(o.kind == "jump" for o in out[same[-1] + 1 :]):
            i = same[-1]
            out[i] = Event(e.kind, out[i].start, e.end, e.direction, e.obj, out[i].count)
        elif out and out[-1].key() == e.key() and e.kind == "jump":
            j = out[-1]
            out[-1] = Event("jump", j.start, e.end, j.direction, j.obj, j.count + 1)
        elif out and out[-1].key() == e.key() and e.kind == "fall":
            continue
        elif out and e.kind == "walk" and out[-1].kind == "room" and out[-1].direction == e.direction:
            continue  # "go left into the next room" already says it
        else:
            out.append(e)
    return out


# ------------------------------------------------------------------------------- wording
_WALK = {
    "left": ["go left", "move left", "walk left", "go to the left", "move to the left", "walk to the left",
             "run left", "head left", "move towards the left", "go towards the left side"],
    "right": ["go right", "move right", "walk right", "go to the right", "move to the right", "walk to the right",
              "run right", "head right", "move towards the right", "go towards the right side"],
}
_CLIMB = {
    ("up", "ladder"): ["climb up the ladder", "go up the ladder", "climb the ladder", "ascend the ladder",
                       "climb up the stairs"],
    ("down", "ladder"): ["climb down the ladder", "go down the ladder", "descend the ladder", "get down the ladder",
                         "climb down the stairs"],
    ("up", "rope"): ["climb up the rope", "go up the rope", "climb the rope", "pull yourself up the rope"],
    ("down", "rope"): ["climb down the rope", "go down the rope", "slide down the rope", "descend the rope"],
}
_JUMP = ["jump", "hop", "leap", "make a jump", "do a jump"]
_JUMP_OVER = ["jump over the {e}", "leap over the {e}", "hop over the {e}", "jump across the {e}",
              "avoid the {e} by jumping"]
_TIMES = {2: ["twice", "two times"], 3: ["three times", "a few times"],
          4: ["several times", "a few times", "again and again"]}
_FALL = ["fall down", "drop down", "fall off the ledge", "drop to the floor below", "fall"]
_PICKUP = {
    "key": ["pick up the key", "grab the key", "get the key", "collect the key", "take the key"],
    "jewel": ["pick up the jewel", "grab the gem", "collect the jewel", "get the treasure", "take the gem",
              "pick up the item"],
    "sword": ["pick up the sword", "grab the sword", "get the sword", "take the sword"],
    "torch": ["pick up the torch", "grab the torch", "get the torch", "take the torch"],
    "amulet": ["pick up the amulet", "grab the amulet", "get the amulet", "collect the amulet"],
}
_DOOR = ["open the door", "unlock the door", "use the key to open the door", "go through the door"]
_ROOM = {
    "left": ["go to the next room on the left", "leave the room to the left", "exit to the left",
             "enter the room on the left"],
    "right": ["go to the next room on the right", "leave the room to the right", "exit to the right",
              "enter the room on the right"],
    "down": ["go down to the room below", "enter the room below", "leave the room going down",
             "go down to the next room"],
    "up": ["go up to the room above", "enter the room above", "leave the room going up", "go up to the next room"],
}
_LASER = ["go through the laser gate", "pass the lasers", "get past the laser gate", "walk through the lasers",
          "cross the laser barrier", "go through the force field", "pass through the laser beams"]
_DIE = ["die", "lose a life", "get killed", "lose one life"]
_DIE_AFTER_FALL = ["fall and die", "fall to your death", "fall down and lose a life"]
_IDLE = ["stand still", "wait", "do nothing", "stay in place", "don't move", "stand there"]
_JOIN = [" and ", " and then ", " then ", ", then ", ", ", " and after that ", ". then "]

_MAX_CLAUSES = 4
_SALIENT = {"pickup": 5, "door": 5, "die": 5, "laser": 4, "room": 4, "climb": 3, "jump": 2, "fall": 2, "walk": 1,
            "idle": 0}


def _clause(e: Event, rng: random.Random) -> str:
    if e.kind == "walk":
        return rng.choice(_WALK[e.direction])
    if e.kind == "climb":
        return rng.choice(_CLIMB[(e.direction, e.obj)])
    if e.kind == "jump":
        base = rng.choice(_JUMP_OVER).format(e=e.obj) if e.obj else rng.choice(_JUMP)
        if e.direction and not e.obj and rng.random() < 0.5:
            base += rng.choice([" to the ", " towards the ", " "]) + e.direction
        if e.count > 1:
            base += " " + rng.choice(_TIMES[min(e.count, 4)])
        return base
    if e.kind == "fall":
        return rng.choice(_FALL)
    if e.kind == "pickup":
        return rng.choice(_PICKUP[e.obj])
    if e.kind == "door":
        return rng.choice(_DOOR)
    if e.kind == "laser":
        return rng.choice(_LASER) + (rng.choice([" to the ", " going "]) + e.direction if rng.random() < 0.4 else "")
    if e.kind == "room":
        return rng.choice(_ROOM[e.direction])
    if e.kind == "die":
        return rng.choice(_DIE)
    return rng.choice(_IDLE)


def _select(evs: list[Event]) -> list[Event]:
    """At most a few clauses, the most telling ones, kept in temporal order."""
    if len(evs) <= _MAX_CLAUSES:
        return evs
    ranked = sorted(range(len(evs)), key=lambda i: (-_SALIENT[evs[i].kind], -(evs[i].end - evs[i].start)))
    return [evs[i] for i in sorted(ranked[:_MAX_CLAUSES])]


def _misspell(word: str, rng: random.Random) -> str:
    if len(word) < 4:
        return word
    i = rng.randrange(1, len(word) - 1)
    op = rng.randrange(3)
    if op == 0:
        return word[:i] + word[i + 1] + word[i] + word[i + 2 :]  # swap two letters
    if op == 1:
        return word[:i] + word[i + 1 :]  # drop one
    return word[:i] + word[i] + word[i:]  # double one


def described(evs: list[Event]) -> list[Event]:
    """The events a description of ``evs`` words, in order (every description of a clip words the same)."""
    return _merge(_select(evs))


def reordered(evs: list[Event], rng: random.Random, tries: int = 12) -> list[Event] | None:
    """The described events of ``evs`` in another order, as a description would word them (a
    death stays last: nothing after it is the player's doing, so a description never says
    otherwise and a text-only reader could spot one that did); None where no order differs (fewer
    than two distinct events)."""
    evs = described(evs)
    last = [evs.pop()] if evs and evs[-1].kind == "die" else []
    keys = [e.key() for e in evs + last]
    for _ in range(tries):
        order = rng.sample(evs, len(evs)) + last
        if [e.key() for e in _merge(order)] != keys:
            return order
    return None


_OPPOSITE = {"left": "right", "right": "left", "up": "down", "down": "up"}
ENEMIES = ("skull", "snake", "spider")  # what _enemy_near names


def altered(evs: list[Event], rng: random.Random, tries: int = 12) -> list[Event] | None:
    """The described events of ``evs`` with one of them changed in a word its clause always says:
    a walk, climb or room change the other way, another item picked up, another enemy jumped
    over (a jump's or laser's own direction is worded only at times, so it is not changed). The
    rest and the order stay; None where no event can be changed so that the wording differs."""
    evs = described(evs)
    keys = [e.key() for e in evs]
    can = [i for i, e in enumerate(evs) if e.kind in ("walk", "climb", "room") and e.direction in _OPPOSITE
           or e.kind == "pickup" and e.obj in _PICKUP or e.kind == "jump" and e.obj in ENEMIES]
    for _ in range(tries if can else 0):
        i = rng.choice(can)
        e = evs[i]
        if e.kind in ("walk", "climb", "room"):
            new = replace(e, direction=_OPPOSITE[e.direction])
        else:
            pool = _PICKUP if e.kind == "pickup" else ENEMIES
            new = replace(e, obj=rng.choice([o for o in pool if o != e.obj]))
        out = evs[:i] + [new] + evs[i + 1 :]
        if [x.key() for x in _merge(out)] != keys:
            return out
    return None


def describe(evs: list[Event], rng: random.Random) -> str:
    """One instruction for a list of events; the same ``rng`` state gives the same text."""
    evs = described(evs)
    clauses: list[str] = []
    i = 0
    while i < len(evs):
        e = evs[i]
        nxt = evs[i + 1] if i + 1 < len(evs) else None
        if e.kind == "fall" and nxt is not None and nxt.kind == "die":
            clauses.append(rng.choice(_DIE_AFTER_FALL))
            i += 2
            continue
        clauses.append(_clause(e, rng))
        i += 1
    text = clauses[0]
    for c in clauses[1:]:
        text += rng.choice(_JOIN) + c
    if len(clauses) > 1 and rng.random() < 0.1:
        text = "first " + text
    words = text.split(" ")
    if rng.random() < 0.2:  # dropped articles, as in quick typing
        words = [w for w in words if not (w == "the" and rng.random() < 0.6)]
    if rng.random() < 0.1:
        k = rng.randrange(len(words))
        words[k] = _misspell(words[k], rng)
    text = " ".join(words)
    r = rng.random()
    if r < 0.15:
        text = text[:1].upper() + text[1:]
    elif r < 0.18:
        text = text.upper()
    if rng.random() < 0.1:
        text += rng.choice([".", "!", " ."])
    return text


def descriptions(evs: list[Event], n: int, seed: int) -> list[str]:
    """``n`` descriptions of the same events, distinct where the wording allows."""
    rng = random.Random(seed)
    out: list[str] = []
    for _ in range(n * 4):
        d = describe(evs, rng)
        if d not in out:
            out.append(d)
        if len(out) == n:
            break
    while len(out) < n:
        out.append(describe(evs, rng))
    return out
