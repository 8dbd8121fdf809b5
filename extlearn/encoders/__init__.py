"""Frozen pretrained encoders (text and image) and the per-data-set feature cache."""
