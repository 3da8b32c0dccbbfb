"""Hypothesis profiles and example budgets for the property tests.

"ci" (the default) keeps every property test to its stated number of examples, derandomized so CI
is repeatable; "deep" runs DEEP_FACTOR times as many with fresh randomness, on demand:
`HYPOTHESIS_PROFILE=deep bash scripts/test.sh`. Write `@settings(max_examples=examples(n))`.
"""

import os

from hypothesis import HealthCheck, settings

DEEP_FACTOR = 20
_QUIET = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]

settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True, suppress_health_check=_QUIET)
settings.register_profile("deep", deadline=None, print_blob=True, suppress_health_check=_QUIET)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "deep"):
    raise ValueError(f"HYPOTHESIS_PROFILE must be 'ci' or 'deep', got {PROFILE!r}")
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """Examples for one property test: n under "ci", DEEP_FACTOR * n under "deep"."""
    return n * DEEP_FACTOR if PROFILE == "deep" else n
