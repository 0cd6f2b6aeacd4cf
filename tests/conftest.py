import os

from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# CI draws the same examples every run (a new random corner case shows up locally, where the
# example database keeps it, not as a one-off red CI run); locally the search stays random.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
