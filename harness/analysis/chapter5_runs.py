"""The chapter-5 experiments' numbers per run (section 5.4's terms), from a bench output folder's
run documents: `chapter5-runs.csv`, which REPRODUCTION.md's chapter-5 claims read beside the
summaries, as `poleharness reproduce` and scripts/chapter5-runs write it.

For every run of the suites fig5.*, sec5.* and rig864-*, one row: the suite, the variant's label,
the seed, the trials, the collapses (trials ended by a collapse; a trial the cycle aborted before
the hand-over is not one), the aborted trials, the longest learner phase (s), how it ended
("samples": cut short by the run's sample budget) and its number, the collapses before it and the
learner's time ("training time") and the rig's whole time before it, the run's learning_s and
rig_s, the eq 5.2 trace (tau = 0.2) over the learner's trials at the end, the median of the last
50 such trials and of them all, the collapses before that trace first reaches `REASONABLE_S`
("inf": never; section 5.4.1's length of a poor start), the coefficient of variation of the
trials between the run's 100,000th and 200,000th learner samples (the second half of figure 5.4's
200,000 sample run), for a run whose learning stops after N collapses (figure 5.3's
`stop_learning_after`) the median learner trial over the 50 trials up to the N-th collapse and
over the trials after it, why the run stopped and its run id.
"""

from __future__ import annotations

import csv
import io
import json
import statistics
from pathlib import Path
from typing import Any

from poleharness.bench.summaries import read_summary
from poleharness.results import atomic_write, make_dir
from poleharness.stats import trace

FIELDS = ("suite", "label", "seed", "trials", "collapses", "aborted", "longest_s", "longest_ended", "longest_trial",
          "collapses_before", "learning_s_before", "rig_s_before", "learning_s", "rig_s", "trace_end_s",
          "median_last50_s", "median_s", "collapses_to_reasonable", "cv_100k_200k", "median_before_stop_s",
          "median_after_stop_s", "stop_reason", "run_id")
#: The file's name below a results folder (the claims' `file`).
FILE = "control/chapter5-runs.csv"
#: The suites whose runs are chapter 5's.
PREFIXES = ("fig5.", "rig864-", "sec5.")
#: Section 5.4.1's "reasonable performance", read as the eq 5.2 trace reaching 10 s (the thesis
#: gives no number; its figures' traces rise from about 1 s to hundreds).
REASONABLE_S = 10.0
#: Figure 5.4's window: the second half of a 200,000 sample run, in learner samples.
WINDOW = (100_000, 200_000)


def _cv(seconds: list[float]) -> float | None:
    """The population coefficient of variation (standard deviation over mean), None for fewer
    than two values."""
    return statistics.pstdev(seconds) / statistics.fmean(seconds) if len(seconds) > 1 else None


def row(suite: str, label: str, document: dict[str, Any]) -> dict[str, Any]:
    """The CSV row of one run document (module note)."""
    trials = document["trials"]
    dt = document["plant"]["dt"]
    learned = [t for t in trials if t["ended"] != "aborted"]  # the trials the learner had a phase in
    seconds = [t["seconds"] for t in learned]
    metrics = document["metrics"]
    out: dict[str, Any] = {
        "suite": suite, "label": label, "seed": document["seed"], "trials": len(trials),
        "collapses": sum(t["ended"] == "collapse" for t in trials),
        "aborted": sum(t["ended"] == "aborted" for t in trials),
        "learning_s": round(metrics.get("learning_s", sum(seconds)), 2), "rig_s": round(metrics.get("rig_s", 0.0), 2),
        "stop_reason": document["stop_reason"], "run_id": document["run_id"],
    }
    if not learned:  # every trial aborted before the hand-over: nothing more to say
        return out
    longest = max(learned, key=lambda t: t["seconds"])
    before = trials[:trials.index(longest)]
    stop = document["learner"]["params"].get("stop_learning_after")
    if stop:
        ends = [i for i, t in enumerate(learned) if t["ended"] == "collapse"]
        if len(ends) >= stop and ends[stop - 1] + 1 < len(learned):
            cut = ends[stop - 1] + 1
            out["median_before_stop_s"] = round(statistics.median(seconds[max(0, cut - 50):cut]), 2)
            out["median_after_stop_s"] = round(statistics.median(seconds[cut:]), 2)
    traced = trace(seconds)
    reached = next((i for i, v in enumerate(traced) if v >= REASONABLE_S), None)
    done, window = 0, []
    for t in learned:
        if WINDOW[0] <= done and done + t["steps"] <= WINDOW[1]:
            window.append(t["seconds"])
        done += t["steps"]
    cv = _cv(window)
    rig = sum(sum((t.get("phases") or {}).values()) for t in before) * dt
    return {**out, "longest_s": round(longest["seconds"], 2), "longest_ended": longest["ended"],
            "longest_trial": longest["trial"],
            "collapses_before": sum(t["ended"] == "collapse" for t in before),
            "learning_s_before": round(sum(t["seconds"] for t in before), 2), "rig_s_before": round(rig, 2),
            "trace_end_s": round(float(traced[-1]), 2),
            "median_last50_s": round(statistics.median(seconds[-50:]), 2),
            "median_s": round(statistics.median(seconds), 2),
            "collapses_to_reasonable": "inf" if reached is None else sum(
                t["ended"] == "collapse" for t in learned[:reached]),
            "cv_100k_200k": "" if cv is None else round(cv, 3)}


def runs(out: Path) -> list[dict[str, Any]]:
    """The rows of every chapter-5 run in the bench folder `out` (its control-summary.csv and
    run documents), ordered by suite, label and seed."""
    summary = [r for r in read_summary(out / "control-summary.csv") if r["suite"].startswith(PREFIXES)]
    rows = [row(r["suite"], r["learner"], json.loads((out / r["file"]).read_text())) for r in summary]
    return sorted(rows, key=lambda r: (r["suite"], r["label"], r["seed"]))


def write(rows: list[dict[str, Any]], target: Path) -> Path:
    """`rows` as CSV at `target` (atomically; a folder the machine refuses is `WriteFailed`)."""
    text = io.StringIO()
    writer = csv.DictWriter(text, FIELDS, lineterminator="\r\n")
    writer.writeheader()
    writer.writerows(rows)
    make_dir(target.parent)
    return atomic_write(target, text.getvalue())
