"""Clips of play with instructions: the human demo, exploration, the narrator, pairs, storage."""
