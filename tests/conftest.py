"""Shared fixtures: the Table 1 rig and its two plants (built once per session)."""

from __future__ import annotations

import pytest

from pneutrack.params import Rig
from pneutrack.plant import Plant, make_plant


@pytest.fixture(scope="session")
def rig() -> Rig:
    return Rig()


@pytest.fixture(scope="session")
def paper_plant(rig: Rig) -> Plant:
    return make_plant(rig, "paper")


@pytest.fixture(scope="session")
def rig_plant(rig: Rig) -> Plant:
    return make_plant(rig, "rig")
