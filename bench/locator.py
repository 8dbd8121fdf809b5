"""The agent locator against RAM on every frame of the human demo.

For each frame (the screen after each action) the locator is given that screen and the one 5
frames later (for its moving-blob fallback). RAM says where the player is; "within 3 px" uses
the colour rule's measured offset (pixel x = RAM x + 2.7, pixel y = 315 - RAM y). Frames are
grouped by what the locator reported: colour rule, fallback, nothing.

    python bench/locator.py --demo ../shared/data/atari-demo/MontezumaRevenge.demo [--frames N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from extlearn.data.demo import SEGMENT, _ckpt_index, load_demo  # noqa: E402
from extlearn.encoders.locator import locate, ram_position  # noqa: E402
from extlearn.game import ram as R  # noqa: E402
from extlearn.game.emulator import make_ale, write_ram  # noqa: E402

GAP = 5


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demo", type=Path, required=True)
    ap.add_argument("--frames", type=int, help="only the first N frames")
    args = ap.parse_args()
    demo = load_demo(args.demo, args.frames)
    starts = [0] + [int(f) for f in demo.checkpoint_frames if f > 0]
    ale = make_ale()
    found, err, ram_xy, t_locate = [], [], [], 0.0
    for k, start in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else demo.frames
        ale.reset_game()
        if start > 0:
            write_ram(ale, demo.checkpoint_rams[_ckpt_index(demo, start)])
        screens, rams = [], []
        for f in range(start, min(end + GAP, demo.frames)):  # GAP frames into the next segment, for the last ones
            ale.act(int(demo.actions[f]))
            screens.append(ale.getScreenRGB())
            rams.append(ale.getRAM().copy())
        n = end - start
        later = [screens[min(i + GAP, len(screens) - 1)] for i in range(n)]
        t0 = time.perf_counter()
        loc = locate(np.stack(screens[:n]), np.stack(later))
        t_locate += time.perf_counter() - t0
        for i in range(n):
            x, y = ram_position(rams[i])
            found.append(loc[i, 2])
            err.append(max(abs(loc[i, 0] - x), abs(loc[i, 1] - y)))
            ram_xy.append((int(rams[i][R.ROOM]), x, y))
        assert n <= SEGMENT
    found, err = np.array(found), np.array(err)
    out = {"frames": len(found), "ms_per_frame": round(1e3 * t_locate / len(found), 3)}
    for name, sel in (("colour", found == 1.0), ("fallback", found == 0.5), ("none", found == 0.0)):
        out[name] = {"frames": int(sel.sum()), "share": round(float(sel.mean()), 4)}
        if sel.any() and name != "none":
            out[name]["within_3px"] = round(float((err[sel] <= 3).mean()), 4)
            out[name]["median_error_px"] = round(float(np.median(err[sel])), 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
