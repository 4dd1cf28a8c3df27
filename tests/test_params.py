"""Rig parameters: Table 1 defaults, TOML overrides, and refusal of bad input."""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from pneutrack.errors import ParameterError
from pneutrack.params import PaperParams, RigParams, load_rig, rig_to_toml


def test_defaults_are_table_1() -> None:
    # Reference values: the paper's Table 1 and Eq. (28).
    p = RigParams().paper
    table1 = dict(
        A1=1.26e-3, A2=1.14e-3, B=223.0, k_p0=3.09e-9, k_qa=1.95e-3, k_qb=1.44e-3, L=0.3,
        M=1.0, P10=3.5e5, P20=3.8e5, R=287.0, T_atm=293.0, V0=2.8e-4, kappa=1.4,
    )  # fmt: skip
    for k, v in table1.items():
        assert getattr(p, k) == v, k
    assert (p.x0, p.F0) == (0.143, 0.0)
    d = RigParams().design
    assert (d.K_PF, d.K_PX, d.omega_f) == (0.0125, 200.0, 40.0)


def test_eta_and_stiffness_by_hand() -> None:
    # eta = kappa R T / V0 and K_E = kappa (A1^2 P10 + A2^2 P20) / V0, Eq. (11), by hand.
    p = PaperParams()
    np.testing.assert_allclose(p.eta, 1.4 * 287 * 293 / 2.8e-4, rtol=1e-15, atol=0)
    np.testing.assert_allclose(
        p.K_E, 1.4 * (1.26e-3**2 * 3.5e5 + 1.14e-3**2 * 3.8e5) / 2.8e-4, rtol=1e-15, atol=0
    )
    np.testing.assert_allclose(p.eta * p.k_p0, 1.29920595, rtol=1e-8, atol=0)  # leak pole, trap 3


def test_toml_file_overrides_a_subset(tmp_path: Path) -> None:
    f = tmp_path / "rig.toml"
    f.write_text("[paper]\nM = 2.5\nF_c = 0\n[design]\nK_PX = 150\n[timing]\nsubsteps = 4\n")
    rig = load_rig(f)
    assert rig.paper.M == 2.5 and rig.paper.F_c == 0.0 and rig.design.K_PX == 150.0
    assert rig.timing.substeps == 4 and isinstance(rig.timing.substeps, int)
    assert rig.paper.A1 == 1.26e-3  # untouched keys keep Table 1


def test_round_trip_through_toml() -> None:
    rig = RigParams().with_overrides(paper={"M": 1.7}, supply={"P_s": 5.2e5})
    assert RigParams.from_mapping(tomllib.loads(rig_to_toml(rig))) == rig


def test_every_field_is_documented() -> None:
    rig = RigParams()
    for name in rig.to_dict():
        for f in fields(getattr(rig, name)):
            assert f.metadata.get("unit") and f.metadata.get("doc"), f"[{name}] {f.name}"


@pytest.mark.parametrize(
    ("tables", "needle"),
    [
        ({"paper": {"A2": 2e-3}}, "[paper] A2 = 0.002"),
        ({"paper": {"A1": -1.0}}, "[paper] A1 = -1.0"),
        ({"paper": {"M": 0}}, "[paper] M = 0"),
        ({"paper": {"V0": 1e-5}}, "[paper] V0"),
        ({"paper": {"P10": -3.0}}, "[paper] P10"),
        ({"paper": {"x0": 0.31}}, "[paper] x0 = 0.31"),
        ({"paper": {"kappa": 2.0}}, "[paper] kappa"),
        ({"paper": {"M": "heavy"}}, "[paper] M = 'heavy': must be a number"),
        ({"paper": {"M": True}}, "[paper] M = True"),
        ({"paper": {"Mass": 1.0}}, "unknown key [paper] Mass"),
        ({"valves": {"b": 0.3}}, "unknown rig table [valves]"),
        ({"supply": {"P_s": 0.9e5}}, "[supply] P_s"),
        ({"supply": {"P_s": 3.6e5}}, "max(P10, P20)"),
        ({"design": {"K_PF": 0.0}}, "[design] K_PF = 0.0"),
        ({"sensors": {"x_bits": 12.5}}, "[sensors] x_bits = 12.5"),
        ({"timing": {"delay_samples": 2}}, "[timing] delay_samples = 2"),
        ({"friction": {"F_s": 10.0}}, "[friction] F_s = 10.0"),
        ({"safety": {"x_soft_max": 0.5}}, "[safety] x_soft_max = 0.5"),
    ],
)
def test_bad_values_are_refused_naming_the_key(
    tables: dict[str, dict[str, object]], needle: str
) -> None:
    with pytest.raises(ParameterError) as exc:
        RigParams.from_mapping(tables)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_nothing_is_half_applied() -> None:
    base = RigParams()
    with pytest.raises(ParameterError):
        base.with_overrides(paper={"M": 3.0, "A2": 5.0})
    assert base == RigParams()  # frozen, and no partially updated copy escapes


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (None, "not found"),
        ("[paper\nM = 1", "not valid TOML"),
        ("[paper]\nfoo = 1\n", "unknown key [paper] foo"),
        ("[paper]\nB = -3\n", "[paper] B = -3.0: allowed >= 0"),
        ("paper = 3\n", "must be a table"),
    ],
)
def test_rig_file_errors(tmp_path: Path, content: str | None, needle: str) -> None:
    f = tmp_path / "r.toml"
    if content is not None:
        f.write_text(content)
    with pytest.raises(ParameterError) as exc:
        load_rig(f)
    assert needle in str(exc.value)
    assert str(f) in str(exc.value)
