"""Grids of PPO runs: a spec, runners (a local process pool or Ray), statistics, plots, report."""
