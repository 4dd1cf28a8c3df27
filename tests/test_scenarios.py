"""Scenarios: builtin files, references, round trip, refusal of bad files."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from pneutrack.errors import ScenarioError
from pneutrack.params import Rig
from pneutrack.scenarios import SCENARIOS, load_scenario, parse_scenario


@pytest.mark.parametrize("name", SCENARIOS)
def test_builtin_scenarios_load_check_and_round_trip(name: str, rig: Rig) -> None:
    sc = load_scenario(name, rig)
    assert sc.name == name and sc.steady and sc.paper_figure
    again = parse_scenario(tomllib.loads(sc.to_toml()), sc.source)
    assert again == sc
    r = sc.references(rig)
    assert r.shape == (round(sc.duration / rig.timing.Ts), 2)
    np.testing.assert_array_equal(r[0], [rig.paper.F0, rig.paper.x0])


def test_fig7a_references(rig: Rig) -> None:
    r = load_scenario("fig7a").references(rig)
    k = round(0.5 / rig.timing.Ts)
    np.testing.assert_array_equal(r[k - 1], [0.0, 0.143])
    np.testing.assert_allclose(r[k], [500.0, 0.193], rtol=1e-15, atol=0)


def test_sine_starts_at_zero_and_has_its_amplitude(rig: Rig) -> None:
    sc = load_scenario("fig10b")
    t = np.arange(0, 8, 1e-3)
    d = sc.deviations(t)
    assert not d[t < 0.5].any()  # nothing before the start
    np.testing.assert_allclose(np.abs(d[:, 0]).max(), 300.0, rtol=1e-6, atol=0)
    np.testing.assert_allclose(np.abs(d[:, 1]).max(), 0.04, rtol=1e-6, atol=0)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('name = "a"\n', "missing key 'duration'"),
        ('name = "a"\nduration = -1\n', "duration = -1 must be > 0"),
        ('name = "a"\nduration = 1\nfoo = 2\n', "unknown key 'foo'"),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 0.1 }]\n', "missing key 'height'"),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 2.0, height = 1 }]\n', "after the end"),
        (
            'name = "a"\nduration = 1\n[x_ref]\nsines = [{ amplitude = 0.01, frequency = 0 }]\n',
            "frequency = 0",
        ),
        (
            'name = "a"\nduration = 1\n[metrics]\nsteady = [[0.5, 2.0]]\n',
            "need t0 < t1 <= duration",
        ),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 0.1, height = 5000.0 }]\n', "F_limit"),
        (
            'name = "a"\nduration = 1\n[x_ref]\nsteps = [{ t = 0.1, height = -0.14 }]\n',
            "soft limits",
        ),
        ("name = [\n", "not valid TOML"),
    ],
)
def test_malformed_or_out_of_range_files_are_refused(
    tmp_path: Path, rig: Rig, text: str, needle: str
) -> None:
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f, rig)
    assert needle in str(exc.value)


def test_unknown_name() -> None:
    with pytest.raises(ScenarioError, match="allowed fig7a"):
        load_scenario("fig11")
