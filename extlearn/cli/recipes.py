"""`extlearn recipes`: the named recipes, what each sets and the pack that verifies it."""

from __future__ import annotations

import json

from extlearn.recipes import DEFAULT_RECIPES, RECIPE_SETTINGS, RECIPES


def _row(recipe) -> dict:
    settings = recipe.settings()
    if "align_model" in settings:  # the shipped folder, as the package names it (not this machine's path)
        settings["align_model"] = "extlearn/align/shipped/" + recipe.model[0].name
    return {"name": recipe.name, "reward": recipe.reward,
            "default_for": sorted(k for k, v in DEFAULT_RECIPES.items() if v == recipe.name),
            "settings": settings, "summary": recipe.summary, "verified_by": recipe.verified_by,
            "verdict": recipe.verdict}


def cmd_recipes(args) -> int:
    rows = [_row(r) for r in RECIPES.values()]
    if args.json:
        print(json.dumps(rows))
        return 0
    for row in rows:
        default = f" (the default for --reward {', '.join(row['default_for'])})" if row["default_for"] else ""
        print(f"{row['name']}{default}\n  {row['summary']}")
        if row["settings"]:
            sets = row["settings"]
            print("  sets: " + ", ".join(f"{k} = {sets[k]}" for k in RECIPE_SETTINGS if k in sets))
        verified = f"verified by {row['verified_by']}: " if row["verified_by"] else ""
        print(f"  {verified}{row['verdict'] or 'not verified'}")
    print("\nextlearn rl train --recipe NAME (or recipe = \"NAME\" in a grid spec); a setting given beside it is taken "
          "over the recipe's.")
    return 0


def add_commands(sub) -> None:
    q = sub.add_parser("recipes", help="the named recipes (model, shaping form, lambda, smoothing, preset) and the "
                                       "pack that verifies each")
    q.add_argument("--json", action="store_true", help="print them as one JSON list")
    q.set_defaults(func=cmd_recipes)
