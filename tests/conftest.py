"""Shared fixtures: the Table 1 rig and its two plants (built once per session)."""

from __future__ import annotations

import pytest

import pneutrack
from pneutrack.params import RigParams
from pneutrack.plant import Plant, make_plant


def pytest_report_header(config: pytest.Config) -> str:
    """Which pneutrack is under test: the first line to read when an editable install
    points at another checkout (``PYTHONPATH=src`` must win; child processes inherit it)."""
    return f"pneutrack: {pneutrack.__file__}"


@pytest.fixture(scope="session")
def rig() -> RigParams:
    return RigParams()


@pytest.fixture(scope="session")
def paper_plant(rig: RigParams) -> Plant:
    return make_plant(rig, "paper")


@pytest.fixture(scope="session")
def rig_plant(rig: RigParams) -> Plant:
    return make_plant(rig, "rig")
