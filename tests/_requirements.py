"""What a test needs from outside the package: skipped with the reason where it is missing."""

import os

import pytest


def missing(what: str) -> None:
    """A test's outside requirement (the shared data, a browser) is not on this machine: the
    test is skipped and says why, so that a correct install elsewhere exits 0; in CI
    (``UAIBOT_DAVINCI_CI=1``, set by ``.ci/run``, which has all of it) it fails instead."""
    if os.environ.get("UAIBOT_DAVINCI_CI") == "1":
        pytest.fail(f"{what} (required in CI)")
    pytest.skip(what)
