"""Names shared by the layers (light: the command line imports this without torch)."""

# Reward kinds: no language (ExtOnly), LEARN's model (Ext+Lang), Ext-LEARN.
REWARD_KINDS = ("none", "learn", "ext-learn")
# Potential forms: phi = P(match), or LEARN's p_related - p_unrelated = 2P - 1.
FORMS = ("learn", "prob")
DEFAULT_FORM = "prob"  # measured: bench/potential_form.py (LEARN's form pays for losing a life)
