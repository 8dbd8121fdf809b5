"""Pictures of tasks: a start frame with the goal marked, and a gallery of all 15."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from extlearn.common.errors import ExtlearnError
from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.tasks import GOAL_TOLERANCE, TASKS, Task, start_ram

SCALE = 3
GOAL_COLOUR = (255, 255, 0)
START_COLOUR = (0, 255, 255)


def screen_xy(x: int, y: int) -> tuple[int, int]:
    """Screen pixel (column, row) of the player's feet for RAM coordinates (measured)."""
    return x + 3, 323 - y


def start_frame(task: Task, ckpt_dir: str | Path, noops: int = 9, frameskip: int = 4) -> np.ndarray:
    """The RGB screen after the task's set-up NOOPs (deterministic)."""
    ale = make_ale()
    ale.reset_game()
    write_ram(ale, start_ram(task, ckpt_dir))
    for _ in range(noops * frameskip):
        ale.act(0)
    return ale.getScreenRGB()


def font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow built without FreeType
        return ImageFont.load_default()


def annotate(frame: np.ndarray, task: Task, title: str, goal_frame: np.ndarray | None = None) -> Image.Image:
    """The frame scaled up, start and goal boxes drawn, a title underneath.

    With ``goal_frame`` (the screen when a solution reached the goal) it is shown beside.
    """
    frames = [frame] if goal_frame is None else [frame, goal_frame]
    h, w = frame.shape[:2]
    pad = 30
    img = Image.new("RGB", (w * SCALE * len(frames) + 4 * (len(frames) - 1), h * SCALE + pad), (0, 0, 0))
    draw = ImageDraw.Draw(img)
    for i, f in enumerate(frames):
        ox = i * (w * SCALE + 4)
        img.paste(Image.fromarray(f).resize((w * SCALE, h * SCALE), Image.NEAREST), (ox, 0))
        for (x, y), colour, tol in (
            (task.goal_xy, GOAL_COLOUR, GOAL_TOLERANCE),
            (task.start_xy, START_COLOUR, 0),
        ):
            cx, cy = screen_xy(x, y)
            box = (ox + (cx - tol - 4) * SCALE, (cy - tol - 20) * SCALE,
                   ox + (cx + tol + 4) * SCALE, (cy + tol) * SCALE)
            draw.rectangle(box, outline=colour, width=2)
    draw.text((4, h * SCALE + 6), title, fill=(255, 255, 255), font=font(16))
    return img


def task_picture(task: Task, ckpt_dir: str | Path, goal_frame: np.ndarray | None = None) -> Image.Image:
    title = f"task {task.id}: room {task.start_room} {task.start_xy} -> {task.goal_text}   (cyan start, yellow goal)"
    return annotate(start_frame(task, ckpt_dir), task, title, goal_frame)


def gallery(ckpt_dir: str | Path, columns: int = 5) -> Image.Image:
    tiles = [annotate(start_frame(t, ckpt_dir), t, f"{t.id}: room {t.start_room} -> {t.goal_text}")
             for t in TASKS.values()]
    tw, th = tiles[0].size
    rows = -(-len(tiles) // columns)
    sheet = Image.new("RGB", (columns * (tw + 8), rows * (th + 8)), (40, 40, 40))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % columns) * (tw + 8), (i // columns) * (th + 8)))
    return sheet.resize((sheet.width // 2, sheet.height // 2), Image.LANCZOS)


def save_png(img: Image.Image, out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ExtlearnError(f"{out}: expected a .png file name", setting="out")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        img.save(out)
    except OSError as e:
        raise ExtlearnError(f"{out}: cannot write ({e.strerror or e})", setting="out") from None
    return out
