"""Named recipes: a reward kind with every setting that makes it work, in one place.

A recipe names the reward model, the shaping form, lambda, phi's smoothing, the PPO preset and
the model's runtime, and the committed pack that verifies it. ``extlearn rl train`` takes the
default recipe of its ``--reward`` (``--recipe NAME`` for another, ``--recipe bare`` for none),
a grid spec takes ``recipe = "NAME"``, and the Python API builds its pieces from one::

    from extlearn.recipes import default_recipe
    recipe = default_recipe("ext-learn")                 # ext-learn-v3-kept
    potential = recipe.potential("climb down the ladder")
    shaping = recipe.shaping_config()                    # ShapingConfig(lam=1.0, shaping="kept", ...)

A setting given beside a recipe (a flag, a spec key, a keyword) is taken over the recipe's.

A recipe only fills in settings: a run is what its settings are, so a run of a recipe has the id
the same settings had before recipes existed (the runs of ``results/verify-report/v3`` are
``ext-learn-v3-kept``'s), and ``TrainArgs``' own defaults never change under old runs' ids.
When a later grid verifies a better recipe, the default moves here, with a CHANGELOG line.

Light on purpose (no torch): the command line lists and applies recipes before anything loads.
"""

from __future__ import annotations

from dataclasses import dataclass

from extlearn.align.shipped import MODEL_3
from extlearn.common.errors import ExtlearnError
from extlearn.kinds import KINDS
from extlearn.rl.args import TrainArgs
from extlearn.rl.presets import get_ppo_preset

# What a recipe sets: fields of extlearn.rl.args.TrainArgs (align_model from the recipe's model).
RECIPE_SETTINGS = ("align_model", "shaping", "lam", "phi_smooth", "preset", "model_runtime")


@dataclass(frozen=True)
class Recipe:
    name: str
    reward: str | None  # the reward kind it is for (None: any)
    summary: str
    verified_by: str | None = None  # the committed pack whose runs are this recipe's
    verdict: str = ""  # what that pack shows, in one line
    model: tuple[str, str] | None = None  # a shipped reward model: (folder, digest), extlearn.align.shipped
    shaping: str | None = None
    lam: float | None = None
    phi_smooth: int | None = None
    preset: str | None = None
    model_runtime: str | None = None

    def settings(self) -> dict:
        """The TrainArgs fields it sets for its reward kind: only those the kind reads (a
        recipe's lambda means nothing to ExtOnly), and the PPO preset, which every run reads."""
        values = {"align_model": str(self.model[0]) if self.model else None,
                  **{name: getattr(self, name) for name in RECIPE_SETTINGS[1:]}}
        reads = KINDS[self.reward].reads if self.reward else ()
        return {k: v for k, v in values.items() if v is not None and (k == "preset" or k in reads)}

    def train_args(self, **given):
        """``TrainArgs`` of one run of this recipe; ``given`` fields are taken over the recipe's."""
        return TrainArgs(**resolve(given, self.name)[1])

    def potential(self, text: str, n_envs: int = 1, **kw):
        """The recipe's potential for ``text`` (``load_potential``'s other arguments in ``kw``:
        the oracle needs ``task`` and ``ckpt_dir``)."""
        from extlearn.shaping.potentials import load_potential

        s = self.settings()
        return load_potential(self.reward, s.get("align_model"), text, n_envs,
                              smooth=s.get("phi_smooth", 1), runtime=s.get("model_runtime", "torch"), **kw)

    def shaping_config(self):
        """The recipe's ``ShapingConfig``, its gamma the PPO preset's."""
        return self.train_args(task=1, out="").shaping_config(self.ppo.gamma)  # task and folder: not the recipe's

    @property
    def ppo(self):
        """The recipe's PPO preset (``extlearn.rl.presets``: its settings and ``env_preset``)."""
        return get_ppo_preset(self.train_args(task=1, out="").preset)


_VERDICT_V3 = ("1.37x ExtOnly's success AUC [1.03, 2.22], report tasks 5, 7, 10, 11 x 10 seeds x 100k; not the "
               "words': another task's words get 1.41x, right against wrong 0.97x [0.81, 1.15] "
               "(results/verify-report/v3-wrongwords)")
RECIPES = {r.name: r for r in (
    Recipe("ext-learn-v3-kept", "ext-learn",
           "reward model 3 (extlearn/align/shipped/ext-learn-v3), phi kept at termination (LEARN's form), lambda 1, "
           "phi the mean of the last 4 windows, PPO preset fast",
           verified_by="results/verify-report/v3", verdict=_VERDICT_V3, model=MODEL_3,
           shaping="kept", lam=1.0, phi_smooth=4, preset="fast", model_runtime="torch"),
    Recipe("extonly-fast", "none", "unshaped PPO (ExtOnly), preset fast: the baseline every verification grid "
           "compares against", verified_by="results/verify-report/oracle",
           verdict="ExtOnly's 40 report-task runs, the denominator of every headline ratio", preset="fast"),
    Recipe("oracle-kept", "oracle-progress", "the RAM oracle (progress along the stored solution; a control, "
           "it reads the game's memory), kept, lambda 1, preset fast", verified_by="results/verify-report/oracle",
           verdict="2.03x ExtOnly [1.46, 3.63] on the report tasks (one form at one lambda, not a ceiling)",
           shaping="kept", lam=1.0, preset="fast"),
    Recipe("random-kept", "random", "random phi (a control: i.i.d. uniform each step), kept, lambda 1, preset "
           "fast", verified_by="results/verify-report/v3",
           verdict="0.33x ExtOnly on the report tasks: a phi of that size and noise does not pay",
           shaping="kept", lam=1.0, preset="fast"),
    Recipe("learn-kept", "learn", "LEARN's action-frequency model (--align-model: a run of extlearn align train "
           "--model learn; none ships), kept (its own form), lambda 1, preset fast: the paper's baseline beside "
           "ext-learn-v3-kept", verdict="not verified yet: LEARN has been measured under the potential form only "
           "(results/verify-100k)", shaping="kept", lam=1.0, preset="fast"),
    Recipe("bare", None, "no recipe: every setting at TrainArgs' own default (the potential form, lambda 1, "
           "preset learn, the first shipped model extlearn/align/shipped/ext-learn), as runs before recipes"),
)}
# The recipe a reward kind gets where none is named; a kind not here gets bare.
DEFAULT_RECIPES = {"ext-learn": "ext-learn-v3-kept", "none": "extonly-fast", "oracle-progress": "oracle-kept",
                   "random": "random-kept", "learn": "learn-kept"}


def get_recipe(name: str) -> Recipe:
    try:
        return RECIPES[name]
    except (KeyError, TypeError):
        raise ExtlearnError(f"{name!r}: expected one of {', '.join(RECIPES)} (extlearn recipes lists them)",
                            setting="recipe") from None


def default_recipe(reward: str) -> Recipe:
    """The recipe ``reward`` gets where none is named (``bare`` for a kind without one)."""
    return RECIPES[DEFAULT_RECIPES.get(reward, "bare")]


def resolve(given: dict, recipe: str | None = None) -> tuple[Recipe, dict]:
    """The recipe and the run's settings: ``given`` (the fields set by hand; reward among them or
    not) over the recipe's. No ``recipe``: the reward's default recipe (ExtOnly's without a reward)."""
    reward = given.get("reward")
    if recipe is None:
        chosen = default_recipe(reward or "none")
    else:
        chosen = get_recipe(recipe)
        if chosen.reward is not None and reward is not None and reward != chosen.reward:
            raise ExtlearnError(f"{recipe} is a recipe for reward {chosen.reward}, not {reward}", setting="recipe")
    reward = reward or chosen.reward or "none"
    return chosen, {**(chosen.settings() if chosen.reward == reward else {}), **given, "reward": reward}
