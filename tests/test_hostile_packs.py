"""Hostile input, round three (issue 45, item 2): packs prove their members, and ``rerun`` trains
only a grid's own run, named for its id. Each case is one line naming the file or flag, exit 2,
nothing of the input changed, and nothing reaches main()'s last-resort net ("unexpected"). The
commands run from a temporary current folder, with paths relative to it as a user types them."""

import bz2
import json
import os
import shutil
import warnings
import zipfile
from pathlib import Path

import pytest
from packs import members, rewrite_packed
from test_hostile import PACK, RUNS, grid, packed, refused  # noqa: F401 (grid, packed: fixtures)

from extlearn.cli import main
from extlearn.common.archive import write_archive


@pytest.fixture
def here(tmp_path, monkeypatch):
    """The temporary folder as the current one: every path below is relative to it."""
    monkeypatch.chdir(tmp_path)
    return Path(".")


def make_pack(folder: Path, runs) -> Path:
    """A pack of the tuning pack's ``runs`` at ``folder`` (its grid.json, one archive)."""
    folder.mkdir(parents=True)
    shutil.copyfile(PACK / "grid.json", folder / "grid.json")
    held = members(PACK / "runs.zip")
    write_archive(folder / "runs.zip", {f"{r}.json": held[f"{r}.json"] for r in runs})
    return folder


# -- a member's name is its record's run id -----------------------------------------------------

@pytest.mark.parametrize("change", ["task", "kind", "seed", "swapped"])
def test_a_member_named_for_another_run_is_refused(packed, here, capsys, change):  # noqa: F811
    """Counted under the record's task, kind or seed without a word before; packed again as it was."""
    run, f = packed / "runs" / RUNS[0], packed / "runs.zip"
    ident = {"task": {"task": 6}, "kind": {"reward": "random"}, "seed": {"seed": 7}}
    if change == "swapped":  # each member holds the other's record
        held = members(f)
        write_archive(f, {f"{RUNS[0]}.json": held[f"{RUNS[1]}.json"], f"{RUNS[1]}.json": held[f"{RUNS[0]}.json"]})
    else:
        rewrite_packed(run, lambda o: {**o, "identity": {**o["identity"], **ident[change]}})
    rel = Path("packed")
    err = refused(capsys, ["experiments", "report", str(rel)], rel, names=f"{rel / 'runs.zip'}: {RUNS[0]}.json")
    assert "its record is run" in err
    refused(capsys, ["experiments", "pack", str(rel), "--out", "again"], rel, names="runs.zip: ")
    assert not Path("again").exists()


def test_a_run_folder_named_for_another_run_is_not_packed(grid, here, capsys):  # noqa: F811
    res = grid / "runs" / RUNS[0] / "result.json"
    res.write_text(json.dumps({**json.loads(res.read_text()), "identity": {**json.loads(res.read_text())["identity"],
                                                                            "seed": 5}}))
    rel = Path("grid")
    refused(capsys, ["experiments", "pack", str(rel), "--out", "p"], rel,
            names=f"{rel / 'runs' / RUNS[0] / 'result.json'}: its record is run 't04-none-s5-")
    assert not Path("p").exists()


def _write_twins(f: Path, name: str, first: bytes, second: bytes, rest: dict) -> None:
    """An archive holding member ``name`` twice (zipfile writes it, with a warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with zipfile.ZipFile(f, "w") as z:
            for n, data in [(name, first), (name, second), *rest.items()]:
                z.writestr(zipfile.ZipInfo(n + ".bz2", (1980, 1, 1, 0, 0, 0)), bz2.compress(data),
                           compress_type=zipfile.ZIP_STORED)


def test_a_member_given_twice_is_refused_never_the_later_one_read(packed, here, tmp_path, capsys):  # noqa: F811
    """The later member (an AUC of 1e9) made the overall mean 1.7e8; rerun trained from it."""
    f = packed / "runs.zip"
    held = members(f)
    first = held[f"{RUNS[0]}.json"]
    _write_twins(f, f"{RUNS[0]}.json", first, json.dumps({**json.loads(first), "auc": 1e9}).encode(),
                 {f"{RUNS[1]}.json": held[f"{RUNS[1]}.json"]})
    rel = Path("packed")
    for argv in (["experiments", "report", str(rel)], ["experiments", "pack", str(rel), "--out", "again"],
                 ["experiments", "rerun", str(rel), RUNS[0], "--out", "again", "--learn-dir", "nowhere"]):
        err = refused(capsys, argv, rel, names=f"runs.zip: '{RUNS[0]}.json.bz2': in the archive twice")
        assert str(rel / "runs.zip") in err
        assert not Path("again").exists()


# -- pack --share: another pack, never the grid itself --------------------------------------------

@pytest.mark.parametrize("which", ["the grid", "a folder inside it"])
def test_share_of_the_grid_being_packed_is_refused(grid, here, capsys, which):  # noqa: F811
    """A pack of 0 runs pointing back into the grid: deleting the grid after packing lost every run."""
    rel = Path("grid")
    share = rel
    if which == "a folder inside it":
        share = rel / "old"
        share.mkdir()
        shutil.copyfile(rel / "grid.json", share / "grid.json")
    refused(capsys, ["experiments", "pack", str(rel), "--out", "p", "--share", str(share)], rel,
            names=f"--share {share}: is the grid being packed, or inside it")
    assert not Path("p").exists()


# -- shared.json: paths that stay in the results tree; a regular file -----------------------------

def test_a_shared_path_climbing_out_of_the_results_tree_is_refused(here, capsys):
    """The committed packs' paths ("../../verify-100k", "../oracle") read; one that climbs out of
    the results tree and the pack's parent reaches any folder: the pack is no longer portable."""
    make_pack(Path("results/tune-50k/base"), [RUNS[1]])
    lean = make_pack(Path("results/tune-forms/lean"), [RUNS[0]])
    (lean / "shared.json").write_text(json.dumps({"runs": {RUNS[1]: "../../tune-50k/base"}}))
    beside = make_pack(Path("results/tune-forms/beside"), [RUNS[0]])
    shutil.copytree("results/tune-50k/base", "results/tune-forms/base")
    (beside / "shared.json").write_text(json.dumps({"runs": {RUNS[1]: "../base"}}))
    for ok in (lean, beside):  # as committed packs name their shared runs
        assert main(["experiments", "report", str(ok), "--json"]) == 0
        assert json.loads(capsys.readouterr().out.splitlines()[-1])["runs"]["none"] == 2
    away = make_pack(Path("elsewhere/deep/base"), [RUNS[1]])
    climbing = "../../../" + str(away)
    (lean / "shared.json").write_text(json.dumps({"runs": {RUNS[1]: climbing}}))
    err = refused(capsys, ["experiments", "report", str(lean)], lean, away,
                  names=f"{lean / 'shared.json'}: run {RUNS[1]}: '{climbing}' leads out of the results tree")
    assert "unexpected" not in err


@pytest.mark.parametrize("damage, names", [
    ("a run id that is a path", "run '../runs/t04-none-s1-23f8484744': expected a run id"),
    ("a NUL in the path", "expected a pack's path relative to this one"),
    ("an empty path", "run t04-none-s1-23f8484744: '': expected a pack's path relative to this one"),
])
def test_a_shared_entry_that_is_not_a_run_and_a_pack_is_refused(here, capsys, damage, names):
    other = make_pack(Path("other"), [RUNS[1]])
    pack = make_pack(Path("pack"), [RUNS[0]])
    entry = {"a run id that is a path": {f"../runs/{RUNS[1]}": "../other"},
             "a NUL in the path": {RUNS[1]: "../other\0"}, "an empty path": {RUNS[1]: ""}}[damage]
    (pack / "shared.json").write_text(json.dumps({"runs": entry}))
    err = refused(capsys, ["experiments", "report", str(pack)], pack, other, names=f"{pack / 'shared.json'}: run ")
    assert names in err


@pytest.mark.parametrize("what", ["link to /dev/zero", "fifo", "folder", "dangling link"])
def test_a_shared_json_that_is_not_a_regular_file_is_refused(packed, here, capsys, what):  # noqa: F811
    """Skipped before: the report silently covered fewer runs."""
    f = Path("packed") / "shared.json"
    if what == "link to /dev/zero":
        f.symlink_to("/dev/zero")
    elif what == "fifo":
        os.mkfifo(f)
    elif what == "folder":
        f.mkdir()
    else:
        f.symlink_to("nowhere.json")
    rel = Path("packed")
    refused(capsys, ["experiments", "report", str(rel)], rel, names=f"{f}: not a regular file")
    refused(capsys, ["experiments", "pack", str(rel), "--out", "again"], rel, names=f"{f}: not a regular file")
    assert not Path("again").exists()


# -- rerun: a run id, the grid's own run folder, an --out outside the grid ------------------------

@pytest.mark.parametrize("run", ["t04-none\x1b[31m-s0", "t04-none-s0\x07", "t04-none\n-s0", "t04 none",
                                 ".t04-none-s0"])
def test_rerun_refuses_a_run_id_outside_the_id_alphabet_without_echoing_it(grid, here, capsys, run):  # noqa: F811
    err = refused(capsys, ["experiments", "rerun", "grid", run, "--out", "again"], Path("grid"), names="run id")
    assert not any(c in err for c in "\x1b\x07\n"), repr(err)
    assert not Path("again").exists()


@pytest.mark.parametrize("how", ["a link", "a copy named for another run"])
def test_rerun_refuses_a_run_folder_that_is_not_the_grids_own(grid, here, capsys, how):  # noqa: F811
    """A runs/<name> that is a link to a run elsewhere, or whose record is another run, was retrained."""
    other = "t04-none-s5-0123456789"
    if how == "a link":
        shutil.move(grid / "runs" / RUNS[0], "elsewhere")
        (grid / "runs" / other).symlink_to(Path("elsewhere").resolve())
        names = f"{Path('grid') / 'runs' / other}: a symbolic link"
    else:
        shutil.copytree(grid / "runs" / RUNS[0], grid / "runs" / other)
        names = f"its record is run '{RUNS[0]}', not '{other}'"
    refused(capsys, ["experiments", "rerun", "grid", other, "--out", "again", "--learn-dir", "nowhere"],
            Path("grid"), names=names)
    assert not Path("again").exists()


@pytest.mark.parametrize("out", ["grid/runs/again", "grid/again", "./grid/runs/../again"])
def test_rerun_refuses_an_out_inside_the_grid(grid, here, capsys, out):  # noqa: F811
    """The grid's report then counted that seed twice."""
    refused(capsys, ["experiments", "rerun", "grid", RUNS[0], "--out", out, "--learn-dir", "nowhere"], Path("grid"),
            names=f"--out {Path(out)}: inside the grid")
    assert not Path(out).exists()
