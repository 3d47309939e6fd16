"""Runs: a control run's specification, set-up, trial paths and loop (`run`), and a training run (`train`)."""
