"""Shared fixtures; the builders they use live in tests/builders.py (importable as ``builders``)."""

import sys
from pathlib import Path

import pytest

# Shared test builders (tests/builders.py) import as `builders`.
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="module")
def house():
    """A generated house (seed 3), built afresh for each module that asks (test_sim_*)."""
    from semtrack.floorplan.generator import generate_house

    return generate_house(3)
