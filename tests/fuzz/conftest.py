"""Hypothesis profiles for the fuzz suite.

``ci`` (the default): a bounded number of examples per test, so the suite stays in seconds.
``long``: ``HYPOTHESIS_PROFILE=long python -m pytest -q tests/fuzz`` runs 2,000 examples per
test (minutes), the documented longer run (BENCHMARKS.md, issue 11).
"""

from __future__ import annotations

import os
from datetime import timedelta

from hypothesis import HealthCheck, settings

_COMMON = {
    "deadline": timedelta(seconds=10),  # an example that takes this long counts as a hang
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
    "derandomize": False,
    "print_blob": True,
}
settings.register_profile("ci", max_examples=40, **_COMMON)
settings.register_profile("long", max_examples=2000, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
