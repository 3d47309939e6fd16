"""`python -m poleharness` runs the command-line interface."""

from poleharness.cli import main

raise SystemExit(main())
