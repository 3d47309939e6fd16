"""The command line: the typer app and its commands, and the consoles they print to."""
