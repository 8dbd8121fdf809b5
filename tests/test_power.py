"""bench/power.py: the seeds a paired comparison needs, recomputed from a committed pack.

Pure logic on committed packs (no emulator, encoders or shared data): seconds."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "power.py"
Z = 1.959963984540054 + 0.8416212335729143  # z_{0.975} + z_{0.8}


def _power():
    spec = importlib.util.spec_from_file_location("bench_power", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(*args) -> dict:
    out = subprocess.run([sys.executable, str(SCRIPT), *args, "--json"], capture_output=True, text=True, check=True,
                         cwd=ROOT).stdout
    return json.loads(out)


def test_the_formulas_give_the_textbook_answers():
    power = _power()
    # log ratio: SD 1, ratio e -> (z + z)^2 pairs
    assert power.pairs_needed_log_ratio(1.0, math.e) == pytest.approx(Z**2, rel=1e-9)
    # ratio of means, one task: SD of the differences 1, base mean 10, ratio 1.1 -> a difference of 1 -> (z + z)^2
    assert power.seeds_needed_ratio_of_means([1.0], [10.0], 1.1) == pytest.approx(Z**2, rel=1e-9)
    # two tasks of SD 1 and 3: the mean over tasks has variance (1 + 9) / (4 n); base means 4 and 6 -> m_b 5, r 1.2
    assert power.seeds_needed_ratio_of_means([1.0, 3.0], [4.0, 6.0], 1.2) == pytest.approx(Z**2 * 10 / 4, rel=1e-9)
    assert power.seeds_needed_ratio_of_means([1.0], [0.0], 1.3) is None  # nothing to scale by


def test_the_table_on_synthetic_pairs():
    power = _power()
    # task 1: log((a + 1) / (b + 1)) = 0 and log 2 (SD log(2) / sqrt 2); differences 0 and 2 (SD sqrt 2), base mean 1
    table = power.power_table({1: [(1.0, 1.0), (3.0, 1.0)], 2: [(5.0, 5.0)]}, [2.0])
    assert table["tasks"] == [1] and table["pairs"] == 2  # task 2's single pair has no spread: left out
    row = table["log_ratio"]["all"]
    assert row["sd"] == pytest.approx(math.log(2) / math.sqrt(2))
    assert row["at"]["2.0"]["pairs"] == math.ceil(Z**2 / 2)  # (Z SD / log 2)^2 = Z^2 / 2
    mean_row = table["ratio_of_means"]["all"]
    assert mean_row["at"]["2.0"]["seeds_per_task"] == math.ceil(Z**2 * 2)  # (Z sqrt 2 / (1 x 1))^2
    with pytest.raises(ValueError, match="no task with 2 or more pairs"):
        power.power_table({1: [(1.0, 1.0)]}, [1.3])


def test_it_recomputes_the_oracle_spec_statement_from_verify_100k():
    """specs/verify-report-oracle.toml: SD 0.97 of the paired log ratios of results/verify-100k's 20 Ext-LEARN /
    ExtOnly pairs, about 3 seeds per task for 2.2x and 10 for 1.55x (and the about 27 that SD implies for 1.3x)."""
    out = _run("results/verify-100k:ext-learn", "--ratio", "2.2", "1.55", "1.3")
    assert out["pairs"] == 20 and out["tasks"] == [5, 7, 10, 11]
    log = out["log_ratio"]["all"]
    assert log["sd"] == pytest.approx(0.968, abs=0.001)
    assert [log["at"][r]["seeds_per_task"] for r in ("2.2", "1.55", "1.3")] == [3, 10, 27]
    assert out["observed_auc_ratio"] == pytest.approx(0.98, abs=0.005)


def test_on_the_report_task_packs_more_seeds_for_a_smaller_ratio():
    out = _run("results/verify-report/v3:ext-learn", "results/verify-report/oracle:none")
    assert out["pairs"] == 40 and out["seeds_per_task_in_pack"] == 10
    assert out["observed_auc_ratio"] == pytest.approx(1.37, abs=0.005)
    for method in ("log_ratio", "ratio_of_means"):
        at = out[method]["all"]["at"]
        assert at["1.2"]["seeds_per_task"] > at["1.3"]["seeds_per_task"] > 0
        assert 0 < at["1.3"]["power_at_pack"] < 1
    # the same pack's own ExtOnly runs are oracle/'s: the same figures
    assert _run("results/verify-report/v3:ext-learn")["ratio_of_means"] == out["ratio_of_means"]


def test_seeds_keeps_one_machine_s_seeds():
    """ExtOnly's task-7 mean moved between the machines: 62.8 on seeds 0-4, 145.5 on seeds 5-9
    (results/verify-report/README.md), and seeds 5-9 alone give bench/seed_halves.py's 1.22x."""
    early, late = (_run("results/verify-report/v3:ext-learn", "--seeds", s) for s in ("0-4", "5-9"))
    assert early["pairs"] == late["pairs"] == 20 and late["seeds"] == "5-9"
    assert early["ratio_of_means"]["per_task"]["7"]["base_mean"] == pytest.approx(62.8, abs=0.05)
    assert late["ratio_of_means"]["per_task"]["7"]["base_mean"] == pytest.approx(145.5, abs=0.05)
    assert late["observed_auc_ratio"] == pytest.approx(1.22, abs=0.005)
