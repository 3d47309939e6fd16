"""What the tests share that is not a test: test doubles, registries with them added, problems,
fake plugin distributions, the headless browser, and the repository's paths. tests/ is on
sys.path (pyproject.toml's `pythonpath`), so tests import these as `helpers.NAME`."""
