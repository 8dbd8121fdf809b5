"""The repository's size rules, checked on what a clone holds (``git ls-files``): no tracked file
over 2 MiB (weights ship as float16 for it; frames and checkpoints are never committed) and the
committed results under 5 MiB, counted as the tracked files' sizes in bytes (a filesystem's blocks
are not the repository's size: on 2026-12-21 the same files took 4,752 KiB of 4 KiB blocks and
3,139 KiB of bytes)."""

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_FILE = 2 * 1024 * 1024
MAX_RESULTS = 5 * 1024 * 1024


def tracked_sizes() -> dict[str, int]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the size rules are about what the repository tracks")
    names = [n for n in out.decode().split("\0") if n]
    return {n: (ROOT / n).stat().st_size for n in names if (ROOT / n).is_file()}


def test_no_tracked_file_is_over_2_mib():
    big = {n: s for n, s in tracked_sizes().items() if s > MAX_FILE}
    assert not big, f"tracked files over 2 MiB: {big}"


def test_committed_results_stay_under_5_mib():
    sizes = tracked_sizes()
    total = sum(s for n, s in sizes.items() if n.startswith("results/"))
    assert total > 0, "no results tracked: the README's figures are recomputed from results/"
    assert total <= MAX_RESULTS, f"results/ holds {total / 1024:,.0f} KiB of the budget's {MAX_RESULTS // 1024:,} KiB"


def test_regenerable_report_files_are_not_tracked():
    # `extlearn experiments report` writes them from summary.json's runs; committed, they only take budget
    regenerable = [n for n in tracked_sizes() if n.startswith("results/")
                   and (n.endswith("/report.html") or Path(n).name.startswith("fig_"))]
    assert not regenerable, f"regenerable report files tracked: {regenerable}"
