import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def testfloat_dir() -> Path:
    env = os.environ.get("RAP_TESTFLOAT")
    return Path(env) if env else ROOT.parent / "shared" / "testfloat"


@pytest.fixture
def root():
    return ROOT
