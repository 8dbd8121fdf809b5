"""Named recipes (extlearn/recipes.py): the default is the recipe results/ verifies, a recipe only
fills in settings (its runs keep the ids the same settings had), and what is given beside one wins."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from extlearn.common.errors import ExtlearnError
from extlearn.experiments.spec import load_spec, run_id
from extlearn.recipes import DEFAULT_RECIPES, RECIPES, default_recipe, get_recipe, resolve
from extlearn.rl.records import packed_names

ROOT = Path(__file__).resolve().parent.parent
V3_SPEC = ROOT / "specs" / "verify-report-v3.toml"


def pack_runs(pack: Path) -> set[str]:
    """The run ids a committed pack holds: its own members and those it shares with other packs."""
    shared = pack / "shared.json"
    return set(packed_names(pack)) | (set(json.loads(shared.read_text())["runs"]) if shared.is_file() else set())


@pytest.mark.unit
def test_the_default_recipe_is_the_one_results_verifies():
    """Every verified recipe's runs are in its pack: the recipe's run of each task and seed the pack
    trained has the pack's id (the same settings and the same model by digest). The default for
    --reward ext-learn is reward model 3 under kept, as results/verify-report/v3 verifies."""
    assert DEFAULT_RECIPES["ext-learn"] == "ext-learn-v3-kept"
    for name, recipe in RECIPES.items():
        if recipe.verified_by is None:
            continue
        pack = ROOT / recipe.verified_by
        spec = json.loads((pack / "grid.json").read_text())["spec"]
        ids = pack_runs(pack)
        for task in spec["tasks"]:
            for seed in spec["seeds"]:
                args = recipe.train_args(task=task, out="", seed=seed, steps=spec["steps"],
                                         eval_steps=spec["eval_steps"], learn_dir="x")
                assert run_id(args) in ids, f"recipe {name}: task {task} seed {seed} is not a run of {pack}"


@pytest.mark.unit
def test_a_recipe_fills_in_only_what_is_not_given():
    recipe, s = resolve({"reward": "ext-learn"})
    assert recipe.name == "ext-learn-v3-kept"
    assert (s["shaping"], s["lam"], s["phi_smooth"], s["preset"]) == ("kept", 1.0, 4, "fast")
    assert s["align_model"].endswith("ext-learn-v3")
    _, s = resolve({"reward": "ext-learn", "lam": 0.3, "preset": "learn"})
    assert (s["lam"], s["preset"], s["shaping"]) == (0.3, "learn", "kept")
    recipe, s = resolve({}, "oracle-kept")
    assert s["reward"] == "oracle-progress" and s["shaping"] == "kept"
    recipe, s = resolve({"reward": "none"})
    assert s == {"reward": "none", "preset": "fast"}  # a lambda means nothing to ExtOnly: not set
    recipe, s = resolve({"reward": "ext-learn"}, "bare")
    assert recipe.name == "bare" and s == {"reward": "ext-learn"}  # TrainArgs' own defaults, as before recipes
    assert default_recipe("oracle-milestones").name == "bare"
    with pytest.raises(ExtlearnError, match="recipe oracle-kept is a recipe for reward oracle-progress, not none"):
        resolve({"reward": "none"}, "oracle-kept")
    with pytest.raises(ExtlearnError, match="recipe 'v9': expected one of ext-learn-v3-kept"):
        get_recipe("v9")


@pytest.mark.unit
def test_a_spec_naming_a_recipe_is_the_spec_that_writes_it_out(tmp_path, learn_dir):
    """specs/verify-report-v3.toml with its recipe's settings and model replaced by recipe = ...: the
    same grid hash and the same 120 run ids."""
    keep = [line for line in V3_SPEC.read_text().splitlines()
            if not line.startswith(("shaping", "lam", "phi_smooth", "preset", "[align_models]", "ext-learn =",
                                    "learn_dir"))]
    short = tmp_path / "v3.toml"
    short.write_text("\n".join(keep + [f'learn_dir = "{learn_dir}"', 'recipe = "ext-learn-v3-kept"']) + "\n")
    full = tmp_path / "full.toml"
    full.write_text(V3_SPEC.read_text().replace('learn_dir = "../../shared/data/learn"', f'learn_dir = "{learn_dir}"')
                    .replace('"../extlearn/align/shipped/ext-learn-v3"',
                             json.dumps(str(ROOT / "extlearn/align/shipped/ext-learn-v3"))))
    a, b = load_spec(short), load_spec(full)
    assert a.recipe == "ext-learn-v3-kept" and b.recipe is None
    assert a.digest() == b.digest() == json.loads((ROOT / "results/verify-report/v3/grid.json").read_text())["digest"]
    assert sorted(map(run_id, a.runs())) == sorted(map(run_id, b.runs()))
    assert a.as_dict()["recipe"] == "ext-learn-v3-kept" and "recipe" not in b.as_dict()


@pytest.mark.unit
@pytest.mark.parametrize("line, message", [
    ('recipe = "v9"', r"recipe 'v9': expected one of"),
    ('recipe = "oracle-kept"', "recipe oracle-kept is for reward oracle-progress, which rewards does not hold"),
    ("recipe = 3", "recipe = 3: expected a string"),
])
def test_a_bad_recipe_in_a_spec_is_one_line(tmp_path, learn_dir, line, message):
    spec = tmp_path / "g.toml"
    spec.write_text(f'tasks = [4]\nrewards = ["none", "ext-learn"]\nseeds = [0]\nsteps = 64\n'
                    f'learn_dir = "{learn_dir}"\n{line}\n')
    with pytest.raises(ExtlearnError, match=message) as e:
        load_spec(spec)
    assert str(spec) in str(e.value)


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "extlearn", *argv], capture_output=True, text=True, timeout=120)


def test_the_command_line_lists_recipes_and_refuses_a_mismatch(tmp_path, learn_dir):
    listed = _cli("recipes", "--json")
    assert listed.returncode == 0, listed.stderr
    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert set(rows) == set(RECIPES) and rows["ext-learn-v3-kept"]["default_for"] == ["ext-learn"]
    assert rows["ext-learn-v3-kept"]["settings"]["align_model"] == "extlearn/align/shipped/ext-learn-v3"
    assert all((ROOT / r["verified_by"]).is_dir() for r in rows.values() if r["verified_by"])
    text = _cli("recipes")
    assert text.returncode == 0 and "ext-learn-v3-kept (the default for --reward ext-learn)" in text.stdout
    out = tmp_path / "never"
    bad = _cli("rl", "train", "--task", "4", "--recipe", "oracle-kept", "--reward", "none", "--learn-dir",
               str(learn_dir), "--out", str(out))
    assert bad.returncode == 2 and bad.stderr.strip() == (
        "error: --recipe oracle-kept is a recipe for reward oracle-progress, not none")
    assert not out.exists()


def test_rl_train_runs_the_default_recipe_and_says_so(tmp_path, learn_dir):
    """The README's quick command: --reward ext-learn alone runs ext-learn-v3-kept (reward model 3,
    kept, lambda 1, phi_smooth 4, preset fast) and names it."""
    out = tmp_path / "run"
    p = _cli("rl", "train", "--task", "4", "--reward", "ext-learn", "--text", "climb down the ladder", "--steps", "64",
             "--eval-steps", "0", "--learn-dir", str(learn_dir), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "recipe ext-learn-v3-kept, verified by results/verify-report/v3" in p.stderr
    assert f"{out} (ext-learn-v3-kept):" in p.stdout
    args = json.loads((out / "config.json").read_text())["args"]
    assert (args["shaping"], args["lam"], args["phi_smooth"], args["preset"]) == ("kept", 1.0, 4, "fast")
    assert args["align_model"] == str(get_recipe("ext-learn-v3-kept").model[0])


def test_the_readme_python_example_runs(ckpt_dir, tmp_path):
    """The README's Python API block, as written (its LEARN path pointed at this machine's copy)."""
    readme = (ROOT / "README.md").read_text()
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    assert "default_recipe" in block and 'ckpts = "../shared/data/learn/game_state_ckpts"' in block
    code = block.replace('"../shared/data/learn/game_state_ckpts"', json.dumps(str(ckpt_dir)))
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=900,
                       env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.startswith("ext-learn-v3-kept results/verify-report/v3\n")
