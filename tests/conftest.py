"""Test-wide settings: under CI, property tests draw a fixed sequence of examples, so a
run is reproducible (locally they keep exploring new ones)."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
