"""The command line: the root group and `main` (app.py), one module per command group, the
consoles (console.py) and what the commands share (context.py)."""
