"""Frozen pretrained encoders (text and image) and the per-data-set feature cache."""

# Agent-centric crops, crop motion and track (encoders/agent.py): chosen on the select rooms
# (0.648 same-room accuracy vs 0.623 for full-screen grid + motion features) and about 8x
# cheaper per frame (docs/alignment.md, "Alignment results"; bench/encoder_speed.py). The
# full-screen pair stays available: "efficientnet-lite0-grid,efficientnet-lite0-motion".
DEFAULT_IMAGE_FEATURES = "agent"
