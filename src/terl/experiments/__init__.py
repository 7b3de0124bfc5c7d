"""Experiments: the paper's protocols, one lane per (model, seed), the runner and its
executors (a local process pool or Ray), and the results store of a run directory."""
