"""The aggregate document over the seeds of one `run --runs N` or `train --runs N` command
(summary.json; schemas poleharness/summary and poleharness/train-summary)."""

from __future__ import annotations

from pathlib import Path

import poleharness


def run_aggregate(documents: list[dict], files: list[tuple[Path, Path]]) -> dict:
    """The aggregate over seeds: successes and the median trials-to-success with a bootstrap CI."""
    from poleharness.results import finite_or_none
    from poleharness.stats import bootstrap_median_ci, median, trials_or_inf

    values = trials_or_inf([d["metrics"]["trials_to_success"] for d in documents])
    first = documents[0]
    low, high = bootstrap_median_ci(values, seed=first["seed"])
    return {
        "schema": "poleharness/summary",
        "schema_version": 2,
        "command": first["command"],
        "poleharness_version": poleharness.__version__,
        "plant": first["plant"]["name"],
        "learner": first["learner"]["name"],
        "seeds": [d["seed"] for d in documents],
        "runs": [
            {"seed": d["seed"], "run_id": d["run_id"], "file": f[0].name,
             "trials_to_success": d["metrics"]["trials_to_success"]}
            for d, f in zip(documents, files, strict=True)
        ],
        "successes": int(sum(d["metrics"]["trials_to_success"] is not None for d in documents)),
        "errors": sum(d["stop_reason"] == "error" for d in documents),
        "median_trials_to_success": finite_or_none(median(values)),
        "ci": [finite_or_none(low), finite_or_none(high)],
        "confidence": 0.95,
    }



def train_aggregate(documents: list[dict], files: list[tuple[Path, Path]]) -> dict:
    """The median final error over the seeds whose run did not end in an error, and the error count."""
    import numpy as np

    from poleharness.stats import bootstrap_median_ci, median

    errors = np.array([d["metrics"]["final_error"] for d in documents if d["stop_reason"] != "error"])
    median_error, (low, high) = None, (None, None)
    if errors.size:
        median_error, (low, high) = median(errors), bootstrap_median_ci(errors, seed=documents[0]["seed"])
    return {
        "schema": "poleharness/train-summary", "schema_version": 2, "command": documents[0]["command"],
        "poleharness_version": poleharness.__version__, "task": documents[0]["task"]["name"],
        "optimizer": documents[0]["optimizer"]["name"], "seeds": [d["seed"] for d in documents],
        "runs": [{"seed": d["seed"], "run_id": d["run_id"], "file": f[0].name,
                  "final_error": d["metrics"]["final_error"], "flops": d["metrics"]["flops"],
                  "stop_reason": d["stop_reason"]} for d, f in zip(documents, files, strict=True)],
        "errors": len(documents) - errors.size,
        "median_final_error": median_error, "ci": [low, high], "confidence": 0.95,
    }

