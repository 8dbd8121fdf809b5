"""The command line: outputs, and one-line errors (no traceback) for bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SHARED
from PIL import Image

from extlearn.cli import main


def run_cli(*args):
    env = {k: v for k, v in os.environ.items() if k != "EXTLEARN_LEARN_DIR"}
    return subprocess.run([sys.executable, "-m", "extlearn", *args], capture_output=True, text=True, env=env,
                          timeout=300)


def assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for n in needles:
        assert n in lines[0]


def test_verify_json_all_solved(learn_dir, capsys):
    assert main(["tasks", "verify", "--json", "--learn-dir", str(learn_dir)]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["tasks"] == 15 and out["solved"] == 15
    assert [r["task"] for r in out["per_task"]] == list(range(1, 16))
    assert all(r["success"] and 9 < r["steps"] <= 1000 for r in out["per_task"])


def test_verify_fails_on_a_missing_solution(learn_dir, tmp_path, capsys):
    assert main(["tasks", "verify", "--json", "--task", "4", "--solutions", str(tmp_path),
                 "--learn-dir", str(learn_dir)]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["solved"] == 0 and "no stored solution" in out["per_task"][0]["error"]


def test_list_shows_instructions(learn_dir, capsys):
    assert main(["tasks", "list", "--json", "--learn-dir", str(learn_dir)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 15 and rows[3]["instruction"] == "climb down the ladder" and rows[3]["room"] == 4


def test_show_and_gallery_write_pngs(learn_dir, tmp_path):
    assert main(["tasks", "show", "13", "--out", str(tmp_path / "t13.png"), "--learn-dir", str(learn_dir)]) == 0
    assert main(["tasks", "gallery", "--out", str(tmp_path / "g.png"), "--learn-dir", str(learn_dir)]) == 0
    show, gal = Image.open(tmp_path / "t13.png"), Image.open(tmp_path / "g.png")
    assert show.width > 2 * 160 * 3  # start and goal frames side by side
    assert gal.width > 1000 and gal.height > 500


def test_solve_finds_and_stores_an_easy_task(learn_dir, tmp_path):
    assert main(["tasks", "solve", "--task", "12", "--seconds", "60", "--solutions", str(tmp_path),
                 "--learn-dir", str(learn_dir)]) == 0
    rec = json.loads((tmp_path / "task_12.json").read_text())
    assert rec["task"] == 12 and rec["steps"] == rec["noops"] + len(rec["actions"])
    assert main(["tasks", "verify", "--task", "12", "--solutions", str(tmp_path), "--learn-dir", str(learn_dir)]) == 0


def test_missing_learn_dir():
    assert_one_line_error(run_cli("tasks", "verify"), "--learn-dir")


def test_wrong_ckpt_dir(tmp_path):
    assert_one_line_error(run_cli("tasks", "verify", "--ckpt-dir", str(tmp_path / "nope")), "nope", "not a directory")
    assert_one_line_error(run_cli("tasks", "gallery", "--out", str(tmp_path / "g.png"), "--ckpt-dir", str(tmp_path)),
                          "ckpt-1-2.npy")


def test_unknown_task(learn_dir):
    assert_one_line_error(run_cli("tasks", "show", "99", "--out", "x.png", "--learn-dir", str(learn_dir)),
                          "unknown task '99'")


def test_truncated_npy(ckpt_dir, tmp_path):
    for f in ckpt_dir.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "ckpt-6.npy").write_bytes((ckpt_dir / "ckpt-6.npy").read_bytes()[:300])
    assert_one_line_error(run_cli("tasks", "verify", "--task", "6", "--ckpt-dir", str(tmp_path)), "ckpt-6.npy")


def test_malicious_instruction_pickle(tmp_path):
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(b"cos\nsystem\n(Vtouch " + str(tmp_path / "pwned").encode() + b"\ntR.")
    assert_one_line_error(run_cli("tasks", "list", "--instructions", str(evil)), "evil.pkl", "os.system")
    assert not (tmp_path / "pwned").exists()


def test_png_name_required(learn_dir, tmp_path):
    assert_one_line_error(run_cli("tasks", "gallery", "--out", str(tmp_path / "g.jpg"), "--learn-dir", str(learn_dir)),
                          ".png")


# ------------------------------------------------------------------ data commands
DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"


def test_data_build_stats_sheet(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["data", "build", "--demo", str(DEMO), "--out", str(out), "--explore", "20", "--explore-train", "0",
                 "--demo-frames", "800"]) == 0
    capsys.readouterr()
    assert main(["data", "stats", str(out), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    for key in ("clips", "human_clips", "descriptions", "rooms", "train_rooms", "select_rooms", "test_rooms",
                "val_rooms", "vocabulary"):
        assert key in stats
    dropped = stats["dropped_crossing_split"]
    assert stats["human_clips"] + dropped["human"] == 14 and stats["clips"] + sum(dropped.values()) == 34
    assert stats["clips_crossing_split"] == 0 and len(stats["val_rooms"]) == 10
    assert sorted(stats["select_rooms"] + stats["test_rooms"]) == stats["val_rooms"]
    assert main(["data", "sheet", str(out), "--out", str(tmp_path / "s.png"), "-n", "3"]) == 0
    assert Image.open(tmp_path / "s.png").width == 15 * 80


def test_data_bad_input(tmp_path):
    assert_one_line_error(run_cli("data", "build", "--demo", str(tmp_path / "no.demo"), "--out", str(tmp_path / "o")),
                          "no.demo")
    junk = tmp_path / "junk.demo"
    junk.write_bytes(b"\x80\x04not a pickle at all")
    assert_one_line_error(run_cli("data", "build", "--demo", str(junk), "--out", str(tmp_path / "o")), "junk.demo")
    assert_one_line_error(run_cli("data", "stats", str(tmp_path / "nothing")), "not a data-set folder")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("rebuild", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_demo_on_a_tiny_configuration_prints_only_its_stages(tmp_path, learn_dir, rebuild):
    """`extlearn demo` end to end on a tiny configuration: exit 0, a report, the summary as
    the last stdout line, and nothing on stderr but its own stages, epochs and progress (no
    library warnings). Run again, every stage is found done. By default the grid reads the
    Ext-LEARN model that ships; ``--rebuild`` trains one from the demo."""
    import re

    args = ["demo", "--demo", str(DEMO), "--learn-dir", str(learn_dir), "--out", str(tmp_path / "d"),
            "--demo-frames", "11500", "--stride", "150", "--explore", "30", "--epochs", "1",
            "--pairs-per-epoch", "2000", "--tasks", "4", "--steps", "256", "--eval-steps", "64", "--preset", "learn",
            "--workers", "1"] + (["--rebuild"] if rebuild else [])
    proc = subprocess.run([sys.executable, "-m", "extlearn", *args], capture_output=True, text=True, timeout=900,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(summary["runs"]) == {"none", "learn", "ext-learn"} and summary["expected_runs"] == 3
    assert (tmp_path / "d" / "grid" / "report.html").is_file()
    assert (tmp_path / "d" / "align" / "ext-learn").is_dir() == rebuild
    # the default recipe, named by the demo and its report (and read from the package without --rebuild)
    assert "recipe ext-learn-v3-kept" in proc.stderr
    assert "Recipe <code>ext-learn-v3-kept</code>" in (tmp_path / "d" / "grid" / "report.html").read_text()
    grid = json.loads((tmp_path / "d" / "grid" / "grid.json").read_text())["spec"]
    assert (grid["recipe"], grid["shaping"], grid["phi_smooth"]) == ("ext-learn-v3-kept", "kept", 4)
    assert grid["align_models"]["ext-learn"].endswith("ext-learn" if rebuild else "ext-learn-v3")
    own = re.compile(r"^(\[demo \d/4\] |epoch \d+: train loss |  best select-room |grid: +\d+%"
                     r"|grid: \d+/\d+ runs ended |done in )")
    lines = [s for line in proc.stderr.splitlines() for s in line.split("\r") if s.strip()]
    strangers = [s for s in lines if not own.match(s)]
    assert not strangers, strangers[:5]
    assert not any("warn" in s.lower() for s in lines), [s for s in lines if "warn" in s.lower()][:3]
    again = subprocess.run([sys.executable, "-m", "extlearn", *args], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "epoch 1:" not in again.stderr


@pytest.mark.unit
def test_docs_cli_reference_matches_the_parsers():
    """docs/cli.md's option reference is what the parsers say (regenerate it with
    `python -m extlearn.cli.reference docs/cli.md` after changing an option)."""
    from extlearn.cli.reference import MARKER, reference

    text = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    assert MARKER in text, "docs/cli.md lost its marker line"
    assert text.split(MARKER)[1].strip() == reference().strip()
