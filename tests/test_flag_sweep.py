"""Nothing reaches the net (issue 45, "Done when"): every option and argument of every command, walked
from the parsers themselves (``extlearn.cli.build_parser()``, as docs/cli.md is generated), given
out-of-range values: -1, 0, 10**12, 1e309, nan, 2**31, 2**32 - 1, an empty string, a control
character, a byte that is not UTF-8 (from a shell, a lone surrogate), a missing path, "." and ".."
(options that take a path or a word) and no value at all (options taking any number). Each runs in-process,
``main(argv)``, from a fresh temporary current folder, with the command's other arguments valid
(those alone must run). Exit 0, 1 (a command's own "not reproduced" or "not solved") or 2 are all
fine; what is not: main()'s last-resort net (a stderr line with "unexpected"), an exception out of
main(), a refusal without its one ``error:`` line, or a case running for over a minute.

Where a valid value would start long work, the work is bounded (PPO of 64 steps, an alignment epoch
of 256 pairs, a data set of 800 demo frames, a re-run of a 64-step run) or, for two commands,
stopped where it starts, after every check (``REACHED``): ``experiments run``'s PPO pool (its runs
are ``rl train``'s, swept here; a pool of one costs seconds per case) and ``demo``'s first stage
(its stages are commands swept here).
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import time
from pathlib import Path

import pytest
from conftest import SHARED

from extlearn.cli import build_parser, main
from extlearn.cli.reference import _leaves

pytestmark = pytest.mark.slow

DEMO = str(SHARED / "atari-demo" / "MontezumaRevenge.demo")
VALUES = ("-1", "0", str(10**12), "1e309", "nan", "", "\x07", "2147483648", "4294967295", "\udcff")
MISSING = "no/such/path"  # relative: inside the case's own fresh folder, so missing
PATHS = (MISSING, ".", "..")  # and the folder itself (a path with no name), its parent (a name, not its own)
NO_VALUE = None  # an option of nargs "*" given with no value
LIMIT_S = 60


class _Reached(BaseException):
    """Long work was about to start: every check before it passed (not an Exception: main() lets it by)."""


class _TooLong(BaseException):
    pass


def _reached(*args, **kwargs):
    raise _Reached


@pytest.fixture(scope="module")
def world(tmp_path_factory, learn_dir):
    """What the commands' other arguments point to: a small data set with its text features, a LEARN
    run of one short epoch on it, a copy of the stored solutions, a finished grid of one short run
    and its pack, an ``align score`` pairs file, a grid spec."""
    from extlearn.align.train import TrainConfig
    from extlearn.align.train import train as train_alignment
    from extlearn.data.build import BuildConfig, build
    from extlearn.data.store import load_dataset
    from extlearn.encoders.cache import text_features
    from extlearn.experiments.pack import pack_grid
    from extlearn.experiments.runner import run_grid
    from extlearn.experiments.spec import load_spec
    from extlearn.game.solutions import SOLUTIONS_DIR

    root = tmp_path_factory.mktemp("sweep")
    ds = root / "ds"
    build(DEMO, ds, BuildConfig(explore=30, explore_train=0, demo_frames=11_500, stride=150), log=lambda m: None)
    text_features(load_dataset(ds), "minilm")  # the LEARN model's inputs (text only)
    train_alignment(ds, root / "learn-run", TrainConfig(model="learn", epochs=1, pairs_per_epoch=256, eval_pairs=128,
                                                         batch=64), log=lambda m: None)
    solutions = root / "solutions"
    shutil.copytree(SOLUTIONS_DIR, solutions)
    spec = root / "s.toml"
    spec.write_text(f'name = "sweep"\ntasks = [4]\nrewards = ["none"]\nseeds = [0]\nsteps = 64\npreset = "learn"\n'
                    f'eval_steps = 0\nlearn_dir = "{learn_dir}"\n')
    grid = root / "grid"
    assert run_grid(load_spec(spec), grid, workers=1, progress=False)["done"] == 1
    pack_grid(grid, root / "pack")
    pairs = root / "pairs.jsonl"
    pairs.write_text(json.dumps({"start_frame": 0, "text": "climb down the ladder"}) + "\n")
    return {"root": root, "ds": str(ds), "solutions": str(solutions), "spec": str(spec), "grid": str(grid),
            "pack": str(root / "pack"), "run_id": next((grid / "runs").iterdir()).name, "pairs": str(pairs),
            "learn": str(learn_dir), "learn_run": str(root / "learn-run")}


class Copy(str):
    """An input the command writes into (a run, a pack, a data set's cache): copied, for the case that
    uses it only, into the case's own folder under this (relative) name."""

    def __new__(cls, src: str, name: str):
        made = super().__new__(cls, name)
        made.src = src
        return made


def bases(w: dict) -> dict:
    """Each command's valid arguments: positionals, then {option: [values]}."""
    L = w["learn"]
    return {
        ("tasks", "list"): ([], {"--learn-dir": [L]}),
        ("tasks", "show"): (["4"], {"--out": ["t.png"], "--learn-dir": [L]}),
        ("tasks", "gallery"): ([], {"--out": ["g.png"], "--learn-dir": [L]}),
        ("tasks", "verify"): ([], {"--task": ["4"], "--learn-dir": [L]}),
        # every solution is there: searched for only where --solutions changes, for a second
        ("tasks", "solve"): ([], {"--task": ["4"], "--seconds": ["1"], "--solutions": [w["solutions"]],
                                  "--learn-dir": [L]}),
        ("data", "build"): ([], {"--demo": [DEMO], "--out": ["ds"], "--explore": ["10"], "--explore-train": ["0"],
                                 "--demo-frames": ["800"]}),
        ("data", "stats"): ([w["ds"]], {}),
        ("data", "sheet"): ([w["ds"]], {"--out": ["s.png"], "-n": ["2"]}),
        ("align", "features"): ([], {"--data": [Copy(w["ds"], "ds")], "--image-encoder": ["efficientnet-lite0"],
                                     "--workers": ["1"]}),
        ("align", "train"): ([], {"--data": [w["ds"]], "--out": ["run"], "--model": ["learn"], "--epochs": ["1"],
                                  "--pairs-per-epoch": ["256"], "--eval-pairs": ["128"], "--batch": ["64"],
                                  "--loss": ["bce"]}),
        ("align", "eval"): ([w["learn_run"]], {"--data": [w["ds"]]}),
        ("align", "calibrate"): ([Copy(w["learn_run"], "run")], {"--data": [w["ds"]], "--pairs": ["100"],
                                                                        "--method": ["temperature"]}),
        ("align", "score"): ([w["learn_run"]], {"--demo": [DEMO], "--pairs": [w["pairs"]]}),
        ("rl", "train"): ([], {"--task": ["4"], "--out": ["run"], "--reward": ["learn"],
                               "--align-model": [w["learn_run"]], "--steps": ["64"], "--eval-steps": ["0"],
                               "--preset": ["learn"], "--learn-dir": [L], "--json": []}),
        ("shaping", "trace"): ([], {"--task": ["4"], "--align-model": [w["learn_run"]], "--out": ["t.png"],
                                    "--learn-dir": [L], "--random-steps": ["20"]}),
        ("shaping", "diagnose"): ([], {"--task": ["4"], "--align-model": [w["learn_run"]], "--learn-dir": [L],
                                       "--epsilon": ["0"], "--rollouts": ["1"], "--max-steps": ["50"]}),
        ("experiments", "run"): ([w["spec"]], {"--out": ["g"], "--workers": ["1"], "--no-report": []}),
        ("experiments", "report"): ([Copy(w["pack"], "pack")], {}),
        ("experiments", "pack"): ([w["grid"]], {"--out": ["p"]}),
        ("experiments", "rerun"): ([w["pack"], w["run_id"]], {"--out": ["r"]}),
        ("demo",): ([], {"--demo": [DEMO], "--learn-dir": [L], "--out": ["d"], "--demo-frames": ["11500"],
                         "--stride": ["150"], "--explore": ["30"], "--tasks": ["4"], "--steps": ["64"],
                         "--workers": ["1"]}),
    }


# Options that act only beside another: given it, so that their values are checked at all.
BESIDE = {
    # --phi-on-play's settings, checked before the evaluation reads --data (not there: it stops there)
    ("align", "eval", "--epsilon"): {"--phi-on-play": [], "--learn-dir": ["LEARN"], "--data": [MISSING]},
    ("align", "eval", "--rollouts"): {"--phi-on-play": [], "--learn-dir": ["LEARN"], "--data": [MISSING]},
    ("align", "eval", "--max-steps"): {"--phi-on-play": [], "--learn-dir": ["LEARN"], "--data": [MISSING]},
    ("align", "eval", "--seed"): {"--phi-on-play": [], "--learn-dir": ["LEARN"], "--data": [MISSING]},
    ("rl", "train", "--milestone-threshold"): {"--shaping": ["milestone"]},
    ("rl", "train", "--milestone-hold"): {"--shaping": ["milestone"]},
    ("rl", "train", "--milestone-fpr"): {"--shaping": ["milestone"]},
}

# Where long work starts, once every check has passed (see the module's docstring).
REACHED = {
    ("experiments", "run"): ("extlearn.experiments.runner", "_run_local"),
    ("demo",): ("extlearn.experiments.demo", "_stage"),
}


def _name(action: argparse.Action) -> str | int | None:
    long = [s for s in action.option_strings if s.startswith("--")]
    return (long or action.option_strings or [None])[0]


BASE = object()  # a command's own valid arguments, unchanged: it must run (or reach its work)


def cases():
    """(command path, the argument's option string or index among positionals, value) for every
    value-taking argument of every leaf parser; first, each command's own arguments unchanged."""
    for path, parser in _leaves(build_parser()):
        yield path, None, BASE
        positionals = 0
        for a in parser._actions:
            if isinstance(a, (argparse._HelpAction, argparse._VersionAction)) or a.nargs == 0:
                continue
            where = _name(a) or positionals
            positionals += a.option_strings == []
            values = list(VALUES)
            if a.type in (None, str) and not a.choices:
                values += PATHS
            if a.nargs == "*":
                values.append(NO_VALUE)
            for v in values:
                yield path, where, v


def argv_of(path, where, value, w: dict, here: Path) -> list[str]:
    positionals, options = bases(w)[path]
    for copy in [v for v in (*positionals, *(x for vals in options.values() for x in vals)) if isinstance(v, Copy)]:
        shutil.copytree(copy.src, here / copy)
    positionals, options = [str(v) for v in positionals], {k: [str(x) for x in v] for k, v in options.items()}
    for opt, vals in BESIDE.get((*path, where), {}).items():
        options[opt] = [w["learn"] if v == "LEARN" else v for v in vals]
    if isinstance(where, int):
        positionals[where] = value
    elif where is not None:
        options[where] = [] if value is NO_VALUE else [value]
    return [*path, *positionals, *(t for opt, vals in options.items() for t in (opt, *vals))]


def _too_long(signum, frame):
    raise _TooLong


def _run(argv: list[str], path: tuple, monkeypatch):
    """main(argv)'s exit code, or what stopped it: "reached" (the work, see REACHED), "too long", or
    an exception out of main()."""
    import importlib

    with monkeypatch.context() as m:
        if path in REACHED:
            m.setattr(importlib.import_module(REACHED[path][0]), REACHED[path][1], _reached)
        signal.alarm(LIMIT_S)
        try:
            return main(argv)
        except SystemExit as e:
            return e.code
        except _Reached:
            return "reached"
        except _TooLong:
            return "too long"
        except BaseException as e:  # noqa: BLE001  (a traceback out of main: what this looks for)
            return f"raised {type(e).__name__}: {e!r:.300}"
        finally:
            signal.alarm(0)


def test_no_out_of_range_value_of_any_option_reaches_the_net(world, tmp_path, monkeypatch, capsys):
    import extlearn.experiments.report  # noqa: F401  (heavy imports done before the clock runs)
    import extlearn.rl.train  # noqa: F401

    monkeypatch.delenv("EXTLEARN_LEARN_DIR", raising=False)
    monkeypatch.delenv("EXTLEARN_TRACEBACK", raising=False)
    leaves = {path for path, _ in _leaves(build_parser())}
    assert leaves == set(bases(world)), "a command without valid arguments here: add it to bases()"
    old = signal.signal(signal.SIGALRM, _too_long)
    failures, per_command, slowest = [], {}, []
    t0 = time.monotonic()
    try:
        for n, (path, where, value) in enumerate(cases()):
            here = tmp_path / f"{n:04d}"
            here.mkdir()
            monkeypatch.chdir(here)
            argv = argv_of(path, where, value, world, here)
            case = " ".join(repr(t) if t == "" or not t.isprintable() else t for t in argv)
            start = time.monotonic()
            code = _run(argv, path, monkeypatch)
            slowest.append((time.monotonic() - start, case))
            err = capsys.readouterr().err
            monkeypatch.chdir(tmp_path)
            shutil.rmtree(here, ignore_errors=True)  # 1,600 cases: what each wrote goes with it
            counts = per_command.setdefault(" ".join(path), {})
            counts[str(code)] = counts.get(str(code), 0) + 1
            errors = [line for line in err.splitlines() if line.startswith("error:")]
            if value is BASE and code not in (0, "reached"):  # else this command's sweep would test nothing
                failures.append(f"{case}: its valid arguments fail ({code}): {err.strip()[-300:]}")
            elif "unexpected" in err:
                failures.append(f"{case}: reached the net: {errors[-1] if errors else err.strip()[-300:]}")
            elif code not in (0, 1, 2, "reached"):
                failures.append(f"{case}: {code}")
            elif code == 2 and len(errors) != 1:
                failures.append(f"{case}: exit 2 with {len(errors)} error lines: {err.strip()[-300:]}")
    finally:
        signal.signal(signal.SIGALRM, old)
    took = time.monotonic() - t0
    slowest.sort(reverse=True)
    print(f"\n{n + 1} cases in {took:.0f} s; slowest: " + "; ".join(f"{s:.1f} s {c[:90]}" for s, c in slowest[:3]))
    for command, counts in per_command.items():
        print(f"  {command}: {sum(counts.values())} cases, {counts}")
    assert not failures, f"{len(failures)} of {n + 1} cases:\n" + "\n".join(failures)
