"""The repository's folders, for tests that read shipped files (however deep the test file sits)."""

from __future__ import annotations

from pathlib import Path

#: The repository's root (the checkout this test run comes from).
ROOT = Path(__file__).resolve().parents[2]
#: tests/, and the folders of fixtures in it.
TESTS = ROOT / "tests"
DATA = TESTS / "data"
