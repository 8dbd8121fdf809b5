"""Frozen pretrained encoders (text and image) and the per-data-set feature cache."""

# Appearance (pooled + coarse grid) and motion (difference images): the best measured input
# for Ext-LEARN (README, "Alignment results").
DEFAULT_IMAGE_FEATURES = "efficientnet-lite0-grid,efficientnet-lite0-motion"
