"""A contact sheet: clips' 15 frames in a row with their descriptions underneath."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from extlearn.common.errors import ExtlearnError
from extlearn.data.clip import FRAME_INDICES, ClipPlayer
from extlearn.data.store import Dataset
from extlearn.game.render import font as _font


def contact_sheet(ds: Dataset, clips: list[int], scale: float = 0.5) -> Image.Image:
    player = ClipPlayer()
    w, h = int(160 * scale), int(210 * scale)
    font, line = _font(13), 16
    rows = []
    for c in clips:
        frames = player.play(ds.start_ram[c], ds.actions[c], FRAME_INDICES)
        texts = ds.descriptions_of(c)
        head = (f"clip {c}  {ds.clips['source'][c]}  {ds.clips['trajectory'][c]} @ {ds.clips['start_frame'][c]}  "
                f"room {ds.clips['room'][c]}  level {ds.clips['level'][c]}  ({ds.clips['split'][c]})")
        row = Image.new("RGB", (w * len(frames), h + line * (len(texts) + 1) + 6), (20, 20, 20))
        for k, f in enumerate(frames):
            row.paste(Image.fromarray(f).resize((w, h), Image.BILINEAR), (k * w, 0))
        d = ImageDraw.Draw(row)
        d.text((4, h + 2), head, fill=(160, 200, 255), font=font)
        for j, t in enumerate(texts):
            d.text((4, h + 2 + line * (j + 1)), f"- {t}", fill=(255, 255, 255), font=font)
        rows.append(row)
    sheet = Image.new("RGB", (max(r.width for r in rows), sum(r.height + 4 for r in rows)), (60, 60, 60))
    y = 0
    for r in rows:
        sheet.paste(r, (0, y))
        y += r.height + 4
    return sheet


def pick_clips(ds: Dataset, n: int, seed: int, source: str | None = None) -> list[int]:
    # numpy's generator refuses it with a traceback
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ExtlearnError(f"{seed!r}: expected a non-negative integer", setting="seed")
    pool = np.arange(len(ds)) if source is None else np.nonzero(ds.clips["source"] == source)[0]
    if len(pool) == 0:  # an empty sheet is no answer
        raise ExtlearnError(f"{source}: no clip of {ds.path} comes from this source" if source
                            else f"{ds.path}: no clips", setting="source" if source else None)
    rng = np.random.default_rng(seed)
    return sorted(int(c) for c in rng.choice(pool, size=min(n, len(pool)), replace=False))
