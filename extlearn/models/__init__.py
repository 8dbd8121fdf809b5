"""Alignment models: Ext-LEARN (frames + tokens) and the LEARN baseline (action frequencies + sentence)."""

from extlearn.models.ext_learn import ExtLearn, ExtLearnConfig
from extlearn.models.learn import Learn, LearnConfig

MODELS = {"ext-learn": (ExtLearn, ExtLearnConfig), "learn": (Learn, LearnConfig)}
