import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


TESTFLOAT = ROOT / "tests" / "testfloat"       # Berkeley TestFloat-3 vectors, part of the repository


def tf_folder() -> Path:
    """The TestFloat-3 vector folder: ``tests/testfloat`` (or ``$RAP_TESTFLOAT``)."""
    env = os.environ.get("RAP_TESTFLOAT")
    return Path(env) if env else TESTFLOAT


def tf_files() -> list[Path]:
    """The vector files the tests run, one per :func:`tf_expected_names` entry, whether or
    not it exists: tests are parametrized by what the RTL needs, not by what the folder holds, so
    a missing file fails its test instead of silently shrinking the parameter list."""
    folder = tf_folder()
    return [folder / f"{name}.txt.gz" for name in sorted(tf_expected_names())]


def tf_expected_names() -> set[str]:
    """The file stems TestFloat-3 gives for the RTL units' operations (rtl.fpu.engines.FUNCTIONS):
    four rounding-mode files for a rounded function, one for an exact one.  TestFloat-3 has no
    min/max/sign-manipulation or CORDIC functions, so those are checked elsewhere."""
    from rtl.fpu import engines
    names = set()
    for name, info in engines.FUNCTIONS.items():
        if info.unit in ("sign", "cordic") or (info.unit == "compare" and not info.fcc):
            continue
        if info.rounds:
            names |= {f"{name}_r{mode}" for mode in engines.ROUNDING_NAMES}
        else:
            names.add(name)
    return names


@pytest.fixture
def root():
    return ROOT
