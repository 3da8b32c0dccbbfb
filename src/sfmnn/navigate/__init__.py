"""Closed-loop navigation among people (issue 28): a reference planner, the humans it meets, the episode loop.

A floor between `predict/` and `experiments/`: it uses predictors only through their public API.
"""
