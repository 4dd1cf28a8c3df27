"""Shared fixtures: the Table 1 rig and its two plants (built once per session)."""

from __future__ import annotations

import signal

import pytest

import pneutrack
from pneutrack.params import RigParams
from pneutrack.plant import Plant, make_plant


def pytest_report_header(config: pytest.Config) -> str:
    """Which pneutrack is under test: the first line to read when an editable install
    points at another checkout (``PYTHONPATH=src`` must win; child processes inherit it)."""
    return f"pneutrack: {pneutrack.__file__}"


@pytest.fixture(scope="session", autouse=True)
def _sigint_as_in_a_terminal() -> None:
    """A shell starts a background job (``./.ci/run &``, nohup) with SIGINT ignored, and
    that disposition is inherited: the signal tests would then see SIG_IGN where a terminal
    gives Python's KeyboardInterrupt handler. Give the tests the terminal's."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def rig() -> RigParams:
    return RigParams()


@pytest.fixture(scope="session")
def paper_plant(rig: RigParams) -> Plant:
    return make_plant(rig, "paper")


@pytest.fixture(scope="session")
def rig_plant(rig: RigParams) -> Plant:
    return make_plant(rig, "rig")
