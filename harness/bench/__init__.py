"""Suites: task files read into jobs, the resumable runner with its plan, claims and summaries, the code hash, and
where jobs run (the executors)."""
