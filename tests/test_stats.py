"""The grid statistics: intervals that cover what they claim, uneven run counts, pairing.

Pure logic (no emulator, no encoders): seconds."""

import numpy as np
import pytest
from packs import members, read_packed, run_ids

from extlearn.common.errors import ExtlearnError
from extlearn.experiments.stats import mean_interval, paired, ratio_interval

pytestmark = pytest.mark.unit

MU_NONE = np.array([20.0, 5.0, 10.0, 40.0])  # four tasks' true mean AUC without language
EFFECT = np.array([1.5, 1.0, 2.0, 1.2])  # and what a language reward multiplies them by


def _grid(rng, n, shape):
    """Skewed, positive per-run values like AUCs; a seed's luck is shared by its two runs."""
    luck = rng.gamma(shape, 1 / shape, size=(len(MU_NONE), n))
    base = [0.5 * rng.gamma(shape, m / shape, n) + 0.5 * m * luck[t] for t, m in enumerate(MU_NONE)]
    lang = [0.5 * rng.gamma(shape, m / shape, n) + 0.5 * m * luck[t] for t, m in enumerate(MU_NONE * EFFECT)]
    return lang, base


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_intervals_cover_the_truth_at_the_nominal_rate(n):
    """Simulated grids with a known truth: the 95% intervals of the mean over tasks and of the
    paired ratio cover it 95% of the time, within a few points, at 2 to 10 runs per task.
    (The percentile bootstrap used before covered ~75% at 2 runs per task.) An unbounded ratio
    interval covers everything; at 2 runs per task a third of these grids get one (ExtOnly's
    mean not told apart from 0), from 5 runs none."""
    rng = np.random.default_rng(n)
    truth_mean, truth_ratio = MU_NONE.mean(), (MU_NONE * EFFECT).mean() / MU_NONE.mean()
    sims, cover_mean, cover_ratio, unbounded = 1500, 0, 0, 0
    for _ in range(sims):
        lang, base = _grid(rng, n, shape=3.0)
        lo, hi = mean_interval(base)["ci"]
        cover_mean += lo <= truth_mean <= hi
        ri = ratio_interval(lang, base)
        assert ri["unbounded"] == (ri["ci"] is None)
        if ri["unbounded"]:
            unbounded += 1
            cover_ratio += 1
        else:
            lo, hi = ri["ci"]
            assert 0.0 <= lo <= ri["ratio"] <= hi
            cover_ratio += lo <= truth_ratio <= hi
    assert 0.915 <= cover_mean / sims <= 0.985, cover_mean / sims
    assert 0.915 <= cover_ratio / sims <= 0.985, cover_ratio / sims
    assert unbounded / sims <= {2: 0.4, 3: 0.03}.get(n, 0.0), unbounded / sims


def test_ratio_interval_is_fiellers():
    """One task: the textbook Fieller interval (t with n - 1 degrees of freedom); and where the
    delta method's symmetric interval goes below 0, this one stops at 0 for nonnegative data."""
    from scipy.stats import t as student_t

    a = np.array([3.0, 9.0, 4.0, 12.0, 6.0])
    b = np.array([5.0, 7.0, 4.0, 9.0, 6.0])
    n = len(a)
    ma, mb = a.mean(), b.mean()
    vaa, vbb, vab = a.var(ddof=1) / n, b.var(ddof=1) / n, np.cov(a, b)[0, 1] / n
    r, t = ma / mb, student_t.ppf(0.975, n - 1)
    g = t * t * vbb / mb**2
    mid = r - g * vab / vbb
    half = t / mb * np.sqrt(vaa - 2 * r * vab + r * r * vbb - g * (vaa - vab**2 / vbb))
    ri = ratio_interval([a], [b])
    assert ri["ratio"] == pytest.approx(r)
    assert ri["ci"] == pytest.approx([(mid - half) / (1 - g), (mid + half) / (1 - g)])

    rare = [[0.0, 0.0, 0.0, 0.0, 8.0]]  # a kind that succeeds in one run of five
    steady = [[4.0, 5.0, 6.0, 5.0, 5.0]]
    delta_low = (0.32 - student_t.ppf(0.975, 4) * np.std(np.subtract(rare[0], 0.32 * np.array(steady[0])), ddof=1)
                 / 5**0.5 / 5)
    assert delta_low < 0  # the old interval's lower end
    ri = ratio_interval(rare, steady)
    assert ri["ci"][0] == 0.0 and ri["ci"][1] > ri["ratio"] == pytest.approx(0.32)
    # ExtOnly's own mean within noise of 0: no bounded interval
    ri = ratio_interval([[5.0, 6.0, 4.0]], [[0.0, 0.0, 3.0]])
    assert ri["unbounded"] and ri["ci"] is None


def test_uneven_and_single_run_counts():
    # one task with one run beside tasks with two: it borrows the pooled variance
    iv = mean_interval([[1.0, 3.0], [2.0], [5.0, 7.0]])
    assert iv["mean"] == pytest.approx((2 + 2 + 6) / 3) and iv["ci"][0] < iv["mean"] < iv["ci"][1]
    assert mean_interval([[1.0], [2.0]]) == {"mean": 1.5, "ci": None}  # no interval to speak of
    assert mean_interval([[0.0, 0.0], [2.0, 2.0]])["ci"] == [1.0, 1.0]
    assert mean_interval([[], [4.0, 6.0]])["mean"] == 5.0  # a task with no finished run yet
    assert ratio_interval([[1.0, 2.0]], [[0.0, 0.0]]) == {"ratio": None, "ci": None, "unbounded": False}


def _run(task, reward, seed, auc, final, instruction=1):
    return {"task": task, "reward": reward, "seed": seed, "instruction": instruction, "auc": auc,
            "final_successes": final}


def test_paired_by_task_and_seed():
    runs = [_run(4, "none", 0, 2.0, 10), _run(4, "none", 1, 4.0, 20), _run(6, "none", 0, 1.0, 0),
            _run(4, "learn", 0, 3.0, 10), _run(4, "learn", 1, 6.0, 40), _run(6, "learn", 0, 1.0, 2),
            _run(6, "learn", 0, 3.0, 4, instruction=2),  # two instructions on one seed: averaged
            _run(6, "learn", 5, 9.0, 9)]  # no ExtOnly run with seed 5: left out
    p = paired(runs, "learn")
    assert p["pairs"] == 3 and p["tasks"] == 2
    # task 4: (3 + 6) / 2 = 4.5 vs 3; task 6: 2 vs 1 -> (4.5 + 2) / (3 + 1)
    assert p["auc_ratio"] == pytest.approx(6.5 / 4)
    # one degree of freedom (task 4's two pairs; task 6 borrows them): ExtOnly's mean is not
    # told apart from 0, so no bounded interval
    assert p["ci_unbounded"] and p["ci"] is None
    more = runs + [_run(4, "none", s, 3.0 + s % 2, 15) for s in range(2, 8)] + [
        _run(4, "learn", s, 4.5 + s % 2, 30) for s in range(2, 8)]
    q = paired(more, "learn")
    assert q["pairs"] == 9 and not q["ci_unbounded"] and 0 < q["ci"][0] < q["auc_ratio"] < q["ci"][1]
    assert p["auc_diff"]["mean"] == pytest.approx(((1 + 2) / 2 + 1) / 2)
    assert p["final_successes_ratio"] == pytest.approx(((10 + 40) / 2 + 3) / ((10 + 20) / 2 + 0))
    assert p["final_successes_diff"]["mean"] == pytest.approx(((0 + 20) / 2 + 3) / 2)
    assert p["auc_pairs_ahead"] == {"ahead": 3, "level": 0, "behind": 0}
    assert p["final_successes_pairs_ahead"] == {"ahead": 2, "level": 1, "behind": 0}
    assert p["auc_ratio_without_task"] == {"4": pytest.approx(2.0), "6": pytest.approx(1.5)}
    assert paired([_run(4, "none", 0, 0.0, 0), _run(4, "learn", 0, 1.0, 1)], "learn")["auc_ratio"] is None


@pytest.mark.unit
def test_robust_comparison_against_hand_values():
    """IQM of base-normalised scores and the probability of improvement (rliable's), with a
    stratified bootstrap interval that holds the point estimate."""
    from extlearn.experiments.stats import iqm, robust_comparison

    assert iqm(np.array([0.0, 1, 2, 3, 4, 5, 6, 100])) == pytest.approx(3.5)  # the middle half: 2..5
    same = robust_comparison([[1, 2, 3]], [[1, 2, 3]])
    assert same["prob_improvement"]["value"] == pytest.approx(0.5)  # ties count half
    better = robust_comparison([[10, 11], [5, 6]], [[1, 2], [0, 0]])
    assert better["prob_improvement"]["value"] == 1.0 and better["prob_improvement"]["ci"] == [1.0, 1.0]
    assert better["normalized_tasks"] == 1  # the task whose base mean is 0 cannot be normalised
    assert better["iqm_normalized"]["value"] == pytest.approx(iqm(np.array([10, 11]) / 1.5))
    r = robust_comparison([[3, 5, 9, 4]], [[2, 2, 3, 1]])
    lo, hi = r["iqm_normalized"]["ci"]
    assert lo <= r["iqm_normalized"]["value"] <= hi and r["iqm_normalized_base"]["value"] == pytest.approx(1.0, abs=0.2)
    assert robust_comparison([[3, 5, 9, 4]], [[2, 2, 3, 1]]) == r  # fixed seed: the same report every time


def test_first_successes_by_hand(tmp_path):
    """Runs that ever succeed, and the step of each one's first success, from the records."""
    import json

    from extlearn.experiments.stats import first_successes

    def run(name, task, kind, seed, eps):
        folder = tmp_path / name
        folder.mkdir()
        lines = [json.dumps({"step": st, "success": ok}) + "\n" for st, ok in eps]
        (folder / "episodes.jsonl").write_text("".join(lines))
        return {"reward": kind, "task": task, "seed": seed, "folder": folder, "episodes": len(eps)}

    runs = [run("a", 1, "none", 0, [(10, False), (20, False)]),
            run("b", 1, "none", 1, [(30, False), (40, True), (50, True)]),
            run("c", 2, "none", 0, []),
            run("d", 1, "random", 0, [(5, True)])]
    f = first_successes(runs, [1, 2])
    assert f["none"] == {"runs": 3, "succeeded": 1, "share": 1 / 3, "median_step": 40.0,
                         "per_task": {"1": {"runs": 2, "succeeded": 1, "first_steps": [40]},
                                      "2": {"runs": 1, "succeeded": 0, "first_steps": []}}}
    assert f["random"]["per_task"]["2"] == {"runs": 0, "succeeded": 0, "first_steps": []}
    assert f["random"]["median_step"] == 5.0
    # paired by task and seed: d succeeds where a (task 1, seed 0) did not, but task 1 is not a
    # task ExtOnly never solves (b did, at seed 1)
    assert f["random"]["vs_none"] == {"runs": 1, "both": 0, "this_only": 1, "none_only": 0, "neither": 0,
                                      "on_tasks_none_never": 0}
    runs += [run("e", 2, "ext-learn", 0, [(7, False), (9, True)]), run("f", 2, "ext-learn", 1, [(3, True)]),
             run("g", 1, "ext-learn", 1, [(4, False)]), run("h", 1, "ext-learn", 1, [(6, True)]),
             run("i", 1, "ext-learn", 0, [(8, False)]), run("j", 3, "ext-learn", 0, [(2, True)])]
    f = first_successes(runs, [1, 2, 3])
    # e pairs with c (task 2, seed 0; c never succeeds), f has no partner; g and h (two instructions
    # of task 1, seed 1) pair with b, which succeeds; i pairs with a, neither succeeding; task 2 is
    # one ExtOnly never solves, so e and f count there; task 3 has no ExtOnly run, so j counts nowhere
    assert f["ext-learn"]["vs_none"] == {"runs": 4, "both": 1, "this_only": 1, "none_only": 1, "neither": 1,
                                         "on_tasks_none_never": 2}
    assert first_successes(runs, [1])["ext-learn"]["vs_none"] == {  # the tasks asked for, only
        "runs": 3, "both": 1, "this_only": 0, "none_only": 1, "neither": 1, "on_tasks_none_never": 0}
    assert "vs_none" not in f["none"] and "vs_none" not in first_successes(runs[3:], [1, 2])["random"]


def test_a_committed_pack_summarizes_to_its_summary_json():
    """The figures a results README quotes are recomputed from the packed records: summarize
    on a committed pack gives its summary.json exactly."""
    import json
    from pathlib import Path

    from extlearn.experiments.report import finite
    from extlearn.experiments.stats import summarize

    pack = Path(__file__).resolve().parents[1] / "results" / "tune-forms" / "ratchet"
    stored = json.loads((pack / "summary.json").read_text())
    assert json.loads(json.dumps(finite(summarize(pack)), allow_nan=False)) == stored


def test_a_pack_shares_runs_with_another_pack_and_reads_them_back(tmp_path):
    """`pack --share`: runs another committed pack holds byte for byte are listed in shared.json,
    not stored twice, and every reader (summaries, --reuse, rerun) finds them there."""
    import json
    from pathlib import Path

    from extlearn.experiments.pack import pack_grid
    from extlearn.experiments.stats import run_folders, summarize

    results = Path(__file__).resolve().parents[1] / "results"
    pack = results / "tune-forms" / "ratchet"  # its ExtOnly runs are tune-50k/base's
    whole = pack_grid(pack, tmp_path / "whole")  # no sharing: every run copied, the shared ones too
    assert whole["packed"] == 12 and not (tmp_path / "whole" / "shared.json").exists()
    assert len(run_ids(tmp_path / "whole")) == 12
    lean = pack_grid(tmp_path / "whole", tmp_path / "lean", share=(results / "tune-50k" / "base",))
    shared = json.loads((tmp_path / "lean" / "shared.json").read_text())["runs"]
    assert lean["packed"] == 12 and len(shared) == 6 and all("-none-" in r for r in shared)
    assert len(run_ids(tmp_path / "lean")) == 6
    assert summarize(tmp_path / "lean") == summarize(tmp_path / "whole") == summarize(pack)
    assert set(run_folders(tmp_path / "lean")) == set(run_folders(pack)) and len(run_folders(pack)) == 12
    before = {p.name: p.read_bytes() for p in (tmp_path / "lean").iterdir()}
    with pytest.raises(ExtlearnError, match="is the pack being written"):  # its runs shared with themselves
        pack_grid(tmp_path / "whole", tmp_path / "lean", share=(tmp_path / "lean",))
    assert {p.name: p.read_bytes() for p in (tmp_path / "lean").iterdir()} == before
    again = pack_grid(tmp_path / "whole", tmp_path / "lean", share=(results / "tune-50k" / "base",))
    assert again["packed"] == 12 and {p.name: p.read_bytes() for p in (tmp_path / "lean").iterdir()} == before
    # a pack that shares lean's runs back: lean's own runs are not twins of themselves
    pack_grid(tmp_path / "whole", tmp_path / "back", share=(tmp_path / "lean",))
    assert set(json.loads((tmp_path / "back" / "shared.json").read_text())["runs"]) == set(run_folders(pack))
    circular = pack_grid(tmp_path / "whole", tmp_path / "lean",
                         share=(results / "tune-50k" / "base", tmp_path / "back"))
    assert circular["packed"] == 12 and {p.name: p.read_bytes() for p in (tmp_path / "lean").iterdir()} == before
    (tmp_path / "lean" / "shared.json").write_text(json.dumps({"runs": {next(iter(shared)): "../nowhere"}}))
    with pytest.raises(ExtlearnError, match="shared.json: run .*: no finished run at"):
        run_folders(tmp_path / "lean")


def test_a_packed_run_stores_steps_as_differences_and_reads_older_packs_the_same(tmp_path):
    """The step column is stored as the difference from the episode before (``deltas``); the
    records read back are the run's own; a pack packed again is the same bytes; packs of the
    older layouts (one gzip file a run, ``runs/<id>.json.gz``; and before 2026-12-21 every field
    as it is) read the same and are rewritten as one archive when packed again."""
    import gzip
    import json
    import shutil
    from itertools import pairwise
    from pathlib import Path

    from extlearn.experiments.pack import pack_grid
    from extlearn.experiments.stats import summarize
    from extlearn.rl.records import read_episodes

    pack = Path(__file__).resolve().parents[1] / "results" / "tune-forms" / "ratchet"
    run = pack / "runs" / run_ids(pack)[0]
    stored = read_packed(run)
    eps = read_episodes(run / "episodes.jsonl")
    steps = [e["step"] for e in eps]
    assert stored["deltas"] == ["step"] and steps == sorted(steps) and steps[-1] > len(steps)
    assert stored["records"]["step"] == [b - a for a, b in pairwise([0, *steps])]

    once = pack_grid(pack, tmp_path / "once")
    twice = pack_grid(tmp_path / "once", tmp_path / "twice")
    assert once["packed"] == twice["packed"] == 12
    assert (tmp_path / "twice" / "runs.zip").read_bytes() == (tmp_path / "once" / "runs.zip").read_bytes()

    old = tmp_path / "old"  # as packs of 2026-12-17 to 2026-12-21 kept runs (before then, no deltas)
    shutil.copytree(tmp_path / "once", old)
    (old / "runs").mkdir()
    for name, data in members(old / "runs.zip").items():
        obj = json.loads(data)
        folder = old / "runs" / name.removesuffix(".json")
        obj["records"]["step"] = [e["step"] for e in read_episodes(folder / "episodes.jsonl")]
        del obj["deltas"]
        folder.with_name(folder.name + ".json.gz").write_bytes(gzip.compress(json.dumps(obj).encode(), mtime=0))
    (old / "runs.zip").unlink()
    assert summarize(old) == summarize(pack)
    again = tmp_path / "again"
    shutil.copytree(old, again)  # packed again into itself: the runs it holds stay, now in one archive
    assert pack_grid(old, again)["packed"] == 12
    assert not (again / "runs").exists(), "the older files are gone once the archive holds them"
    assert (again / "runs.zip").read_bytes() == (tmp_path / "once" / "runs.zip").read_bytes()
    assert summarize(again) == summarize(pack)

