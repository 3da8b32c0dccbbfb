"""Loads the hypothesis profile (tests/budget.py) before any test module."""

import budget  # noqa: F401  (registers and loads the profile)
