"""`poleharness leaderboard`: boards and ranking, censored scores, IQM and its stratified bootstrap
against rliable, performance profiles, the shipped leaderboard regenerated identically, and its
page in a real headless browser."""

from __future__ import annotations

import json
import math
import shutil
import warnings

import numpy as np
import pytest

from poleharness.analysis.leaderboard import (
    Run,
    boards,
    html_page,
    iqm,
    iqm_rows,
    markdown,
    stratified_bootstrap_ci,
    to_dict,
)
from poleharness.bench.summaries import read_summary
from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.results import write_run

from helpers.browser import headless_chromium
from helpers.documents import reidentified
from helpers.paths import ROOT

SHIPPED = ROOT / "results" / "leaderboard"


def _control(name: str, seed: int, trials: int | None, params: dict | None = None, max_trials: int = 10) -> Run:
    board = {"plant": "barto", "plant_params": {}, "start": "barto", "max_steps": 100, "max_trials": max_trials,
             "max_flops": None}
    return Run("control", board, name, params or {}, None, "dist 1.0", seed, trials_to_success=trials,
               max_trials=max_trials)


def test_censored_scores_ranking_and_profiles():
    runs = [_control("fast", s, t, {"alpha": 1}) for s, t in enumerate([1, 2, 3, 4])]
    runs += [_control("slow", s, t) for s, t in enumerate([5, None, 6, None])]
    runs += [_control("fast", s, 9, {"alpha": 2}) for s in range(2)]  # same name, other parameters
    [board] = boards(runs, resamples=200)
    assert [e.label for e in board.entries] == ["fast [alpha=1]", "slow", "fast [alpha=2]"]
    fast = board.entries[0]
    assert fast.scores == [1.0, 2.0, 3.0, 4.0] and fast.successes == 4 and fast.iqm == 2.5
    slow = next(e for e in board.entries if e.name == "slow")
    assert slow.scores == [5.0, 11.0, 6.0, 11.0] and slow.successes == 2  # failures censored at 10 + 1
    assert slow.iqm == iqm(np.array([5.0, 11.0, 6.0, 11.0])) == 8.5
    profile = dict(zip(board.profile_x, slow.profile, strict=True))
    assert profile[4.0] == 0.0 and profile[5.0] == 0.25 and profile[6.0] == 0.5 and profile[10.0] == 0.5
    assert "trial budget plus one (11)" in board.note
    assert board.name == "profile-01-barto-from-barto-success-100-steps-10-trials.png"


def test_entries_of_one_name_are_told_apart_by_their_differing_parameters():
    runs = [_control("q", s, 3, {"alpha": 0.1, "gamma": 0.9}) for s in range(3)]
    runs += [_control("q", s, 5, {"alpha": 0.5, "gamma": 0.9}) for s in range(3)]
    [board] = boards(runs, resamples=200)
    assert [e.label for e in board.entries] == ["q [alpha=0.1]", "q [alpha=0.5]"]


def test_equal_iqms_share_a_rank_and_overlapping_intervals_are_marked():
    """Competition ranking by IQM alone: two entries of IQM 2 share rank 1, and of two entries of
    IQM 11 (every run censored at 10 + 1) the one with a success is listed first whatever the
    labels' order, both at rank 5; the "not separated" mark follows the IQM intervals' overlap."""
    trials = {"b": [2, 2, 2, 2], "a": [2, 2, 2, 2], "c": [5, 5, 5, 5], "d": [4, 5, 6, 7],
              "alpha": [None] * 4, "omega": [9, None, None, None]}
    runs = [_control(name, seed, t) for name, ts in trials.items() for seed, t in enumerate(ts)]
    [board] = boards(runs, resamples=200)
    listed = [(e.label, e.iqm, e.rank, e.not_separated) for e in board.entries]
    assert listed == [("a", 2.0, 1, False), ("b", 2.0, 1, True), ("c", 5.0, 3, False), ("d", 5.5, 4, True),
                      ("omega", 11.0, 5, False), ("alpha", 11.0, 5, True)]
    assert board.entries[3].iqm_ci[0] <= 5.0 < board.entries[3].iqm_ci[1]  # d's interval holds c's [5, 5]
    assert board.entries[4].iqm_ci[0] > board.entries[3].iqm_ci[1]  # omega's lies above d's
    entries = to_dict([board], ["x"])["boards"][0]["entries"]
    assert [(e["label"], e["rank"], e["not_separated"]) for e in entries] == [(x[0], x[2], x[3]) for x in listed]
    rows = [line.split(" | ")[:3] for line in markdown([board], ["x"]).splitlines() if line.startswith("| ")]
    assert rows[1:] == [["| 1", "", "a"], ["| 1", "≈", "b"], ["| 3", "", "c"], ["| 4", "≈", "d"],
                        ["| 5", "", "omega"], ["| 5", "≈", "alpha"]]


def test_the_shipped_boards_rank_by_iqm_alone_and_mark_every_overlap():
    """Over every board of the shipped leaderboard.json, from the numbers it records: an entry's
    rank is one more than the number of entries of a lower IQM (equal IQMs share it), and it is
    marked not separated exactly where it shares the rank above or its IQM interval overlaps the
    one above, as "≈" in the Markdown's second column; the shipped boards have ties (the
    optimizers that all stop at one plateau), marks and clear separations."""
    data = json.loads((SHIPPED / "leaderboard.json").read_text())
    tables = [[line.split(" | ")[1] for line in block.splitlines() if line.startswith("| ") and "| entry |" not in line]
              for block in (SHIPPED / "leaderboard.md").read_text().split("\n### ")[1:]]
    ties = marks = clear = 0
    for board, marked in zip(data["boards"], tables, strict=True):
        entries = board["entries"]
        iqms = [e["iqm"] for e in entries]
        ranks = [1 + sum(other < mine for other in iqms) for mine in iqms]
        assert [e["rank"] for e in entries] == ranks, board["title"]
        expected = [False] + [below["rank"] == above["rank"] or (below["iqm_ci"][0] <= above["iqm_ci"][1]
                                                                 and above["iqm_ci"][0] <= below["iqm_ci"][1])
                              for above, below in zip(entries, entries[1:], strict=False)]
        assert [e["not_separated"] for e in entries] == expected, board["title"]
        assert marked == ["≈" if x else "" for x in expected], board["title"]
        ties += sum(a["rank"] == b["rank"] for a, b in zip(entries, entries[1:], strict=False))
        marks, clear = marks + sum(expected[1:]), clear + len(expected) - 1 - sum(expected[1:])
    assert ties and marks and clear


def _rliable_interval(matrix: np.ndarray, reps: int) -> tuple[float, tuple[float, float]]:
    from rliable import library, metrics

    with warnings.catch_warnings():  # arch's note on RandomState
        warnings.simplefilter("ignore", FutureWarning)
        point, interval = library.get_interval_estimates(
            {"x": matrix}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps,
            random_state=np.random.RandomState(0))
    return float(point["x"][0]), (float(interval["x"][0][0]), float(interval["x"][1][0]))


@pytest.mark.parametrize("strata", [1, 2])
def test_iqm_and_its_interval_equal_rliables(strata):
    rows = [r for r in read_summary(ROOT / "results" / "control" / "policy-search-summary.csv")
            if r["learner"] in ("predictor-eb", "bayesopt")]
    scores = {name: np.array([float(r["trials_to_success"] or 5001) for r in rows if r["learner"] == name])
              for name in ("predictor-eb", "bayesopt")}
    runs = min(len(v) for v in scores.values())  # bayesopt runs 60 seeds, predictor-eb 200
    matrix = np.column_stack([v[:runs] for v in list(scores.values())[:strata]])  # runs x tasks, as rliable takes them
    columns = [matrix[:, j] for j in range(strata)]
    theirs_point, theirs = _rliable_interval(matrix, reps=2000)
    assert math.isclose(iqm(matrix), theirs_point, rel_tol=1e-12)
    ours = stratified_bootstrap_ci(columns, iqm_rows, resamples=50_000)
    # The Monte Carlo spread of a 2000-resample bound, from our own replicates: rliable's bounds
    # must lie within 4 of those standard deviations of ours.
    spread = np.std([stratified_bootstrap_ci(columns, iqm_rows, resamples=2000, seed=k) for k in range(1, 31)], axis=0)
    assert abs(theirs[0] - ours[0]) <= 4 * spread[0] and abs(theirs[1] - ours[1]) <= 4 * spread[1], (
        theirs, ours, spread)


def test_the_shipped_leaderboard_is_regenerated_identically(shipped_boards, shipped_sources):
    """The Markdown, JSON and HTML of results/leaderboard, made by `poleharness leaderboard
    results/control results/training --suites tasks --out results/leaderboard --gallery
    ../gallery/gallery.html` (the figures are left out: they may differ across plotting-library
    versions); the gallery link leads to the shipped gallery."""
    sources = list(shipped_sources)
    gallery = "../gallery/gallery.html"
    assert (SHIPPED / gallery).resolve().is_file()
    ranked = shipped_boards
    assert markdown(ranked, sources, gallery) == (SHIPPED / "leaderboard.md").read_text()
    assert json.dumps(to_dict(ranked, sources), indent=1) + "\n" == (SHIPPED / "leaderboard.json").read_text()
    assert html_page(ranked, sources, gallery) == (SHIPPED / "leaderboard.html").read_text()
    assert {b.name for b in ranked} == {p.name for p in (SHIPPED / "figures").iterdir()}
    assert all(e.provider.startswith("poleharness ") for b in ranked for e in b.entries)


def test_the_page_shows_every_table_and_figure_in_a_real_browser(tmp_path):
    with headless_chromium() as browser:
        browser.get((SHIPPED / "leaderboard.html").as_uri())
        shipped = json.loads((SHIPPED / "leaderboard.json").read_text())
        tables = browser.find_elements("css selector", "table.leaderboard")
        images = browser.find_elements("css selector", "img.profile")
        assert len(tables) == len(images) == len(shipped["boards"])
        rows = [len(t.find_elements("css selector", "tbody tr")) for t in tables]
        assert rows == [len(b["entries"]) for b in shipped["boards"]]
        loaded = [browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth > 0", i)
                  for i in images]
        assert all(loaded)
        assert browser.save_screenshot(str(tmp_path / "leaderboard.png"))
        assert (tmp_path / "leaderboard.png").stat().st_size > 10_000


def test_result_documents_are_ranked_and_bad_files_named(cli, registry, tmp_path, monkeypatch):
    monkeypatch.setenv("POLEHARNESS_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "runs"
    folder.mkdir()
    for learner, params in (("linear", {}), ("linear", {"k_theta": -5.0})):
        for seed in range(3):
            spec = RunSpec("barto", learner, Budget(max_trials=4, max_steps=300), seed=seed, start="random",
                           learner_params=params)
            write_run(execute(spec, registry, ["test"]), folder)
    (folder / "bad.json").write_text('{"schema": "poleharness/run"')
    shutil.copytree(folder, tmp_path / "copy")  # a second folder with the same runs: counted once
    result = cli("leaderboard", str(folder), str(tmp_path / "copy"), "--out", str(tmp_path / "out"))
    assert result.code == 0 and result.err.count("bad.json") == 2
    data = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    [board] = data["boards"]
    assert [(e["label"], e["runs"], e["successes"]) for e in board["entries"]] == [
        ("linear [k_theta=-19.0]", 3, 3), ("linear [k_theta=-5.0]", 3, 0)]
    assert board["entries"][0]["provided_by"] == "poleharness 0.1.0"
    assert cli("leaderboard", str(folder), "--out", str(tmp_path / "strict"), "--strict").code == 2
    assert not (tmp_path / "strict").exists()
    missing = cli("leaderboard", str(tmp_path / "absent"), "--out", str(tmp_path / "x"))
    assert missing.code == 2 and "no such results folder" in missing.err and not (tmp_path / "x").exists()


def test_untrusted_names_never_become_paths_and_oversized_files_are_refused(cli, registry, tmp_path, monkeypatch):
    """A valid document whose names try a path escape is ranked as data (its figure's file name is
    made of the name's letters only, inside --out); a file over the size limit is named and skipped."""
    from poleharness import results
    from poleharness.results import seal

    monkeypatch.setenv("POLEHARNESS_CACHE_DIR", str(tmp_path / "cache"))
    folder = tmp_path / "runs"
    folder.mkdir()
    spec = RunSpec("barto", "linear", Budget(max_trials=2, max_steps=100), seed=0, start="random")
    document = execute(spec, registry, ["test"])
    document["plant"]["name"] = "../../escape"
    (folder / "escape.json").write_text(results.to_json(seal(reidentified(document))))
    size = (folder / "escape.json").stat().st_size
    (folder / "big.json").write_text(" " * (size + 1) + "{}")
    monkeypatch.setattr(results, "MAX_DOCUMENT_BYTES", size)
    out = tmp_path / "out"
    result = cli("leaderboard", str(folder), "--out", str(out))
    assert result.code == 0, result.err
    assert "big.json" in result.err and f"larger than the limit of {size:,} bytes" in result.err
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file() and "cache" not in p.parts)
    assert all(p.parts[0] in ("runs", "out") for p in written)
    [board] = json.loads((out / "leaderboard.json").read_text())["boards"]
    assert board["title"].startswith("../../escape from random") and "/" not in board["figure"]
    assert (out / "figures" / board["figure"]).is_file()


def test_a_rewrite_removes_the_figures_of_boards_it_no_longer_has(shipped_boards, shipped_sources, tmp_path):
    """Boards renumber when results change: the figures an earlier write left under other names go,
    and files the leaderboard did not name (not profile-*.png) stay."""
    from poleharness.analysis.leaderboard_figures import write

    stale, other = tmp_path / "figures" / "profile-99-gone.png", tmp_path / "figures" / "notes.txt"
    stale.parent.mkdir()
    stale.write_bytes(b"old")
    other.write_text("mine")
    write(shipped_boards[:2], list(shipped_sources), tmp_path)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(
        [b.name for b in shipped_boards[:2]] + ["notes.txt"])
