"""Frozen pretrained encoders (text and image) and the per-data-set feature cache. The encoders
by name, and the defaults, are in encoders/registry.py."""
