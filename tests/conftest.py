import pytest

from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import parse_map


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
