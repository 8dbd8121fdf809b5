"""Check, then write (issue 45, item 5): every option and input is checked before the first
output line, folder or minute of work."""

from conftest import SHARED
from test_hostile import refused

DEMO = SHARED / "atari-demo" / "MontezumaRevenge.demo"


def test_demo_frames_beyond_the_demo_is_refused_before_the_first_stage(tmp_path, learn_dir, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = refused(capsys, ["demo", "--demo", str(DEMO), "--learn-dir", str(learn_dir), "--out", "d",
                           "--demo-frames", "1000000000000"], tmp_path, names="--demo-frames")
    assert "53061 frames" in err and not (tmp_path / "d").exists()
    assert "[demo" not in capsys.readouterr().out


def test_align_eval_checks_phi_on_play_options_before_the_evaluation(tiny_runs, learn_dir, tmp_path, capsys):
    """A bad --epsilon is named before the evaluation reads --data (which is not there)."""
    base = ["align", "eval", str(tiny_runs["ext-learn"]), "--phi-on-play", "--data", str(tmp_path / "nowhere")]
    refused(capsys, base + ["--learn-dir", str(learn_dir), "--epsilon", "2"], tiny_runs["ext-learn"], names="epsilon")
    refused(capsys, base + ["--learn-dir", str(tmp_path)], tiny_runs["ext-learn"], names=str(tmp_path))
