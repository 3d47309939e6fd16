"""Checks for plugin authors (the conformance checker) and of the shipped reference runs."""
