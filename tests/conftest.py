"""Shared test fixtures: the reference data beside the checkout (``../shared``).

The reference numbers (upstream uaibot 1.2.7 model and test vectors) and the meshes are test
data only; the package never reads them. They are looked for in exactly one place:
``$UAIBOT_DAVINCI_SHARED`` when that variable is set, else ``shared/`` beside this checkout.
Tests that need them are skipped, saying so, when they are missing (in CI they fail: see
``_requirements.missing``).
"""

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

# Tests live by module (collision/, robots/, control/, planning/, render/, analysis/; the
# package as a whole here). The helpers beside this file (_references, _geometry, ...) and the
# few functions one test module lends another (the browser runner, the chain's finite
# differences) are imported by name: every test folder is on the path, as this one is.
for _folder in sorted(Path(__file__).resolve().parent.iterdir()):
    if _folder.is_dir() and not _folder.name.startswith(("_", ".")):
        sys.path.insert(0, str(_folder))

from _requirements import missing  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ["UAIBOT_DAVINCI_SHARED"]) if os.environ.get("UAIBOT_DAVINCI_SHARED") \
    else ROOT.parent / "shared"
REFERENCE_JSON = SHARED / "reference" / "davinci_uaibot.json"
MESH_DIR = SHARED / "meshes" / "davinci"


@pytest.fixture(scope="session")
def ref() -> dict:
    if not REFERENCE_JSON.exists():
        missing(f"reference data not found at {REFERENCE_JSON}; set UAIBOT_DAVINCI_SHARED to "
                "the folder that holds reference/ and meshes/")
    return json.loads(REFERENCE_JSON.read_text())


@pytest.fixture(scope="session")
def mesh_dir() -> Path:
    if not MESH_DIR.is_dir():
        missing(f"reference meshes not found at {MESH_DIR}; set UAIBOT_DAVINCI_SHARED to the "
                "folder that holds reference/ and meshes/")
    return MESH_DIR


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
