import os

import pytest

from hfdlab.saves import autosave
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import parse_map

# pytest-xdist's workers run with COLUMNS=80 and LINES=24 in their environment, which
# every program a test starts would inherit, and Textual (through shutil) takes them
# over the size of its terminal: a 120 × 40 pseudo-terminal's app drew itself at 80 × 24.
for _name in ("COLUMNS", "LINES"):
    os.environ.pop(_name, None)


@pytest.fixture(scope="session", autouse=True)
def _autosave_of_this_run(tmp_path_factory):
    """Every hfdlab the tests start autosaves into a folder of this run (of this
    pytest-xdist worker), never into the user's own data folder, and no two workers
    ever see each other's autosaves (which the lab would offer back at its start)."""
    before = os.environ.get(autosave.ENV)
    os.environ[autosave.ENV] = str(tmp_path_factory.mktemp("autosave"))
    yield
    if before is None:
        os.environ.pop(autosave.ENV, None)
    else:
        os.environ[autosave.ENV] = before


@pytest.fixture(scope="session")
def lab() -> Lab:
    """The built-in FEI lab."""
    return Lab.load()


def make_lab(toml: str, source: str = "test.toml") -> Lab:
    return Lab.from_map(parse_map(toml, source))


ROOM = """
name = "test room"
width = 5.0
height = 4.0
cell = 0.25
[goal]
x = [4.0, 5.0]
y = [0.0, 1.0]
"""
