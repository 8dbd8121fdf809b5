"""The repository's size rules, checked on what a clone holds (``git ls-files``): no tracked file
over 2 MiB (weights ship as float16 for it; frames and checkpoints are never committed) and the
committed results at most 16 MiB on disk (DEVELOPERS.md's budget), as ``du -sk results`` counts
them on a fresh clone: each file rounded up to whole 4 KiB blocks, and a block per folder. (A
small file costs a whole block, so the budget is not the files' bytes: a pack keeps its runs in one archive for it.)"""

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_FILE = 2 * 1024 * 1024
MAX_RESULTS = 16 * 1024 * 1024  # the budget DEVELOPERS.md gives results/ (it was 5 MiB until 2026-12-24)
BLOCK = 4096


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


def disk_usage(sizes: dict[str, int], folder: str) -> int:
    """What ``du`` counts for the tracked files under ``folder`` on a fresh clone: whole blocks."""
    names = [n for n in sizes if n.startswith(folder + "/")]
    folders = {str(p) for n in names for p in Path(n).parents if str(p) == folder or str(p).startswith(folder + "/")}
    return sum(-(-sizes[n] // BLOCK) * BLOCK for n in names) + len(folders) * BLOCK


def test_disk_usage_counts_blocks_and_folders():
    sizes = {"results/a/x.json": 1, "results/a/y.zip": BLOCK + 1, "results/b/c/z": 0, "other/w": 10**6}
    assert disk_usage(sizes, "results") == (1 + 2 + 0) * BLOCK + 4 * BLOCK  # results, a, b, b/c


def test_committed_results_stay_under_16_mib():
    total = disk_usage(tracked_sizes(), "results")
    assert total > 0, "no results tracked: the README's figures are recomputed from results/"
    assert total <= MAX_RESULTS, (f"results/ takes {total / 1024:,.0f} KiB on disk (du -sk), over the budget's "
                                  f"{MAX_RESULTS // 1024:,} KiB")


def test_regenerable_report_files_are_not_tracked():
    # `extlearn experiments report` writes them from summary.json's runs; committed, they only take budget
    regenerable = [n for n in tracked_sizes() if n.startswith("results/")
                   and (n.endswith("/report.html") or Path(n).name.startswith("fig_"))]
    assert not regenerable, f"regenerable report files tracked: {regenerable}"


# A path as a machine writes it: /work/..., /home/..., C:\... (a clone elsewhere has none of them).
ABSOLUTE = __import__("re").compile(r"""(?<![\w.:/])(/(home|work|tmp|root|Users|mnt|opt|var|srv)/|[A-Za-z]:\\)""")


def absolute_paths(text: str) -> list[str]:
    return [m.group(0) for m in ABSOLUTE.finditer(text)]


def test_absolute_path_finder_sees_a_machines_path():
    assert absolute_paths('{"data": {"path": "/work/exp/mr30k"}}') == ["/work/"]
    assert absolute_paths(r'"C:\Users\me\run"') == ["C:\\"]
    assert not absolute_paths('{"name": "mr30k", "url": "https://example.org/home/x", "rel": "runs/work/x"}')


def test_no_shipped_file_holds_an_absolute_path():
    """What ships inside the package (the reward models' configs, the solutions) is read on other
    machines: a path of the machine that built it means nothing there."""
    found = {}
    for path in sorted((ROOT / "extlearn").rglob("*")):
        if path.is_file() and path.suffix in (".json", ".toml", ".txt", ".cfg", ".yaml"):
            hits = absolute_paths(path.read_text(errors="replace"))
            if hits:
                found[str(path.relative_to(ROOT))] = hits
    assert not found, f"shipped files with a machine's path: {found}"
