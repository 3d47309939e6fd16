"""Running: a control run (its set-up, its trial paths, the loop, a trajectory) and a training run, each written as a
result document (the envelope), and the aggregate over seeds."""
