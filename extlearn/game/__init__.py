"""Montezuma's Revenge on ale-py: emulator, RAM map, old-state loading, LEARN's tasks, solver."""
