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


@pytest.fixture(scope="module")
def plan():
    """The asymmetric three-room flat (builders.asymmetric_plan), per module (test_localize_*,
    test_eval_single). A module that defines its own ``plan`` fixture overrides this one."""
    from builders import asymmetric_plan

    return asymmetric_plan()


@pytest.fixture(scope="module")
def loc(plan):
    """A Localizer on the module's ``plan``, without a ray-bank cache on disk."""
    from semtrack.localize.localizer import Localizer

    return Localizer(plan, cache_dir=False)
