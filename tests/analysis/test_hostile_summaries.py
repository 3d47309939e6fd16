"""Summary CSVs are read as untrusted input, as result documents are: a link to a device, a FIFO
or an over-large file named like a summary is rejected in one note (an error under --strict)
before it is opened, and the board is still built from everything else."""

from __future__ import annotations

import os

import pytest

from poleharness.bench.summaries import MAX_SUMMARY_BYTES, read_summary
from poleharness.errors import HarnessError


@pytest.fixture
def hostile(tmp_path, cli):
    """A result folder with one real run and three files no reader may open as summaries."""
    folder = tmp_path / "results"
    assert cli("run", "--learner", "linear", "--plant", "barto", "--max-steps", "50", "--out", str(folder)).code == 0
    (folder / "evil-summary.csv").symlink_to("/dev/zero")
    os.mkfifo(folder / "x-summary.csv")
    with (folder / "big-summary.csv").open("wb") as handle:
        handle.truncate(MAX_SUMMARY_BYTES + 1)  # sparse: its size, not its contents, is refused
    return folder


def test_a_device_a_fifo_and_an_over_large_file_are_notes_not_a_hang(hostile, tmp_path, cli):
    r = cli("leaderboard", str(hostile), "--out", str(tmp_path / "board"))
    assert r.code == 0, r.err
    notes = sorted(line for line in r.err.splitlines() if "rejected" in line)
    assert notes == [
        f"poleharness leaderboard: rejected: cannot read summary '{hostile / 'big-summary.csv'}': larger than the "
        f"limit of {MAX_SUMMARY_BYTES:,} bytes",
        f"poleharness leaderboard: rejected: cannot read summary '{hostile / 'evil-summary.csv'}': not a regular file",
        f"poleharness leaderboard: rejected: cannot read summary '{hostile / 'x-summary.csv'}': not a regular file",
    ]
    assert "linear" in (tmp_path / "board" / "leaderboard.md").read_text()
    strict = cli("leaderboard", str(hostile), "--out", str(tmp_path / "strict"), "--strict")
    assert strict.code == 2 and strict.err.startswith("error: cannot read summary ") and "Traceback" not in strict.err


def test_read_summary_refuses_what_is_not_a_regular_file(hostile):
    for name in ("evil-summary.csv", "x-summary.csv"):
        with pytest.raises(HarnessError, match="not a regular file"):
            read_summary(hostile / name)
