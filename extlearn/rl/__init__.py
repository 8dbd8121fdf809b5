"""PPO (Stable-Baselines3) on LEARN's tasks with language shaping: one run per call of
:func:`extlearn.rl.train.train`, resumable, with per-episode records and a final evaluation; the
records, and the packs that keep finished runs, are read and written by :mod:`extlearn.rl.records`
(no torch)."""
