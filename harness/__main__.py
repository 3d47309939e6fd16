"""`python -m poleharness` runs the command-line interface."""

from poleharness.cli.app import main

raise SystemExit(main())
