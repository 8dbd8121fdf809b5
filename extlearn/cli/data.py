"""`extlearn data …`: the clip/instruction data set: build, stats, sheet; the task rooms' narrator texts."""

from __future__ import annotations

import json
import sys

from extlearn.common.errors import ExtlearnError
from extlearn.data.build import BuildConfig, build, clip_splits
from extlearn.data.room_texts import write_room_texts
from extlearn.data.sheet import contact_sheet, pick_clips
from extlearn.data.store import load_dataset
from extlearn.game.render import save_png


def cmd_data_build(args) -> int:
    given = {"human_descriptions": args.human_descriptions, "explore_descriptions": args.explore_descriptions}
    cfg = BuildConfig(explore=args.explore, explore_train=args.explore_train, explore_select=args.explore_select,
                      seed=args.seed,
                      demo_frames=args.demo_frames, **{k: v for k, v in given.items() if v is not None})
    card = build(args.demo, args.out, cfg, force=args.force, log=lambda m: print(m, file=sys.stderr))
    c = card["counts"]
    print(f"wrote {args.out}: {c['clips']} clips ({c['human_clips']} human, {c['explore_clips']} exploration), "
          f"{c['descriptions']} descriptions, {c['rooms']} rooms; {card['seconds']['total']:.0f}s")
    return 0


def cmd_data_stats(args) -> int:
    ds = load_dataset(args.dir)
    c = ds.card["counts"]
    split = ds.card["split"]
    # recomputed, not read
    crossing = sum(s is None or s != ds.split[i] for i, s in enumerate(clip_splits(ds.ram_trace)))
    stats = {
        "clips": c["clips"],
        "human_clips": c["human_clips"],
        "explore_clips": c["explore_clips"],
        "descriptions": c["descriptions"],
        "rooms": c["rooms"],
        "train_rooms": split["train_rooms"],
        "select_rooms": split["select_rooms"],
        "test_rooms": split["test_rooms"],
        "val_rooms": split["val_rooms"],
        "train_clips": c["train_clips"],
        "select_clips": c["select_clips"],
        "test_clips": c["test_clips"],
        "val_clips": c["select_clips"] + c["test_clips"],
        "clips_crossing_split": crossing,
        "dropped_crossing_split": split["dropped_crossing"],
        "vocabulary": c["vocabulary"],
        "narrator_version": ds.card["narrator_version"],
        "demo_segments_exact": f"{ds.card['demo_check']['exact']}/{ds.card['demo_check']['segments'] - 1}",
    }
    if args.json:
        print(json.dumps(stats))
    else:
        for k, v in stats.items():
            print(f"{k:>20}: {v}")
    return 0


def cmd_data_room_texts(args) -> int:
    card = write_room_texts(args.demo, args.learn_dir, args.out)
    counts = ", ".join(f"room {r}: {n}" for r, n in card["counts"].items())
    print(f"wrote {args.out}: narrator descriptions per task room ({counts}); "
          f"{card['excluded_human_instructions']} left out as human instructions")
    return 0


def cmd_data_sheet(args) -> int:
    ds = load_dataset(args.dir)
    if args.clip:
        bad = [c for c in args.clip if not 0 <= c < len(ds)]
        if bad:
            raise ExtlearnError(f"--clip {bad[0]}: expected a clip index in 0..{len(ds) - 1}")
        if len(set(args.clip)) != len(args.clip):
            raise ExtlearnError(f"--clip {' '.join(map(str, args.clip))}: names a clip twice")
        clips = args.clip
    else:
        if not 1 <= args.n <= 1000:
            raise ExtlearnError(f"-n {args.n}: expected 1..1000 clips")
        clips = pick_clips(ds, args.n, args.seed, args.source)
    out = save_png(contact_sheet(ds, clips), args.out)
    print(f"wrote {out} ({len(clips)} clips)")
    return 0


def add_commands(sub) -> None:
    data = sub.add_parser("data", help="the clip/instruction data set: build, stats, sheet, room-texts")
    dsub = data.add_subparsers(dest="command", required=True)
    q = dsub.add_parser("build", help="regenerate the human demo, explore, narrate, write a data-set folder")
    q.add_argument("--demo", required=True, help="MontezumaRevenge.demo (openai/atari-reset)")
    q.add_argument("--out", required=True, help="data-set folder to create")
    q.add_argument("--explore", type=int, default=BuildConfig.explore,
                   help="exploration clips over every room (default %(default)s; 0 for the human part only)")
    q.add_argument("--explore-train", type=int, default=BuildConfig.explore_train,
                   help="more exploration clips, wholly in the training rooms "
                        "(default %(default)s; 0 for the small build)")
    q.add_argument("--explore-select", type=int, default=BuildConfig.explore_select,
                   help="more exploration clips, wholly in the select rooms, for firmer choices (default "
                        "%(default)s); the test rooms never get any")
    q.add_argument("--human-descriptions", type=int, help="descriptions per human clip (default 8)")
    q.add_argument("--explore-descriptions", type=int, help="descriptions per exploration clip (default 2)")
    q.add_argument("--demo-frames", type=int, help="use only the demo's first N frames (quick builds)")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--force", action="store_true", help="replace an existing folder")
    q.set_defaults(func=cmd_data_build)
    q = dsub.add_parser("stats", help="counts, split and vocabulary of a data set")
    q.add_argument("dir")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_data_stats)
    q = dsub.add_parser("sheet", help="a contact sheet of clips and their descriptions")
    q.add_argument("dir")
    q.add_argument("--out", required=True, help="PNG file to write")
    q.add_argument("-n", type=int, default=8, help="clips to show (default 8)")
    q.add_argument("--clip", type=int, nargs="*", help="these clip indices instead of a random pick")
    q.add_argument("--source", choices=["human", "explore"], help="pick only from this source")
    q.add_argument("--seed", type=int, default=0)
    q.set_defaults(func=cmd_data_sheet)
    q = dsub.add_parser("room-texts", help="the narrator's descriptions of the demo's segments per task room "
                                           "(the contrastive potential's distractors; extlearn/data/room_texts.json)")
    q.add_argument("--demo", required=True, help="MontezumaRevenge.demo (openai/atari-reset)")
    q.add_argument("--learn-dir", required=True, help="LEARN's data folder: its 45 human instructions are left out")
    q.add_argument("--out", required=True, help="JSON file to write")
    q.set_defaults(func=cmd_data_room_texts)
