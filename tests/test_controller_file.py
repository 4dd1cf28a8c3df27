"""The controller file: a round trip steps bit for bit; a bad file is refused in one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pneutrack._types import CONTROLLERS
from pneutrack.cli import main
from pneutrack.controller_file import (
    SCHEMA,
    parse_controller_file,
    read_controller_file,
    rig_sha256,
)
from pneutrack.discrete import build_controller, load_controller
from pneutrack.errors import ParameterError
from pneutrack.export import export_design
from pneutrack.params import RigParams, rig_to_toml
from pneutrack.plant import Plant
from pneutrack.results import read_json, write_json
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate

RIG = RigParams()

#: (controller, anti_windup, shaping, friction_comp): every controller with and without
#: anti-windup, and the options on the controllers that take them.
VARIANTS = [
    *[(name, aw, False, False) for name in CONTROLLERS for aw in (False, True)],
    ("noninteracting", True, True, False),
    ("proposed", False, True, False),
    ("proposed", True, True, True),
]


def _doc(name: str, aw: bool, sh: bool, fc: bool) -> dict[str, Any]:
    data: dict[str, Any] = export_design(RIG, name, anti_windup=aw, shaping=sh, friction_comp=fc)
    return data


@pytest.mark.parametrize(("name", "aw", "sh", "fc"), VARIANTS)
def test_a_loaded_controller_steps_bit_for_bit_as_the_one_built_from_the_rig(
    tmp_path: Path, rig_plant: Plant, name: str, aw: bool, sh: bool, fc: bool
) -> None:
    """2.5 s of fig8a on the virtual rig (steps that saturate the valves at 0.5 s, and with
    friction compensation its pulses from 0.8 s), once with the controller built from the
    rig and once with the one read back from its file: every column equal to the bit."""
    path = write_json(tmp_path / "c.json", _doc(name, aw, sh, fc))
    loaded = load_controller(path)
    built = build_controller(RIG, name, anti_windup=aw, shaping=sh, friction_comp=fc)
    np.testing.assert_array_equal(loaded.S, built.S)
    refs = load_scenario("fig8a", RIG).with_duration(2.5).references(RIG)
    a = simulate(rig_plant, built, refs, seed=2)
    b = simulate(rig_plant, loaded, refs, seed=2)
    np.testing.assert_array_equal(b.data, a.data)
    assert a.meta == b.meta
    if fc:
        assert a.meta["friction_comp"]["trials"] > 0  # the pulses were exercised
    if aw and not sh:  # (shaping keeps the valves out of saturation)
        u = np.abs(np.column_stack([a["u_a"], a["u_b"]]))
        assert np.max(u) == RIG.valve.u_max  # and the saturation


def test_the_file_says_what_it_is_and_where_it_came_from() -> None:
    d = _doc("proposed", True, False, False)
    assert d["schema"] == SCHEMA
    assert d["units"] == {"F_ref": "N", "x_ref": "m", "F": "N", "x": "m", "u_a": "V", "u_b": "V"}
    assert d["operating_point"]["F0"] == RIG.paper.F0 and d["operating_point"]["x0"] == 0.143
    # the valve commands that hold the operating point, as README "Modeling assumptions" says
    np.testing.assert_allclose(d["operating_point"]["u_hold"]["rig"], [-0.027, -0.037], atol=5e-4)
    assert d["converters"]["centre"] == 5.0 and d["converters"]["da_top"] == 4095
    prov = d["provenance"]
    assert prov["rig_sha256"] == rig_sha256(RIG) and len(prov["rig_sha256"]) == 64
    import hashlib

    assert prov["rig_sha256"] == hashlib.sha256(rig_to_toml(RIG).encode()).hexdigest()
    assert prov["created_utc"].endswith("Z") and prov["pneutrack_version"]
    f = parse_controller_file(json.loads(json.dumps(d)))
    assert f.order == 11 and f.anti_windup and np.any(f.L)


def _refusals() -> list[tuple[str, Any, str]]:
    """(label, how to spoil a good document, the key or value the one line must name)."""

    def drop(path: str) -> Any:
        def spoil(d: dict[str, Any]) -> None:
            *parents, last = path.split(".")
            o = d
            for p in parents:
                o = o[p]
            del o[last]

        return spoil

    def put(path: str, value: Any) -> Any:
        def spoil(d: dict[str, Any]) -> None:
            *parents, last = path.split(".")
            o = d
            for p in parents:
                o = o[p]
            o[last] = value

        return spoil

    return [
        ("unknown schema", put("schema", "pneutrack-controller/2"), "pneutrack-controller/2"),
        ("no schema", drop("schema"), "'schema'"),
        ("missing B", drop("discrete.B"), "'discrete.B'"),
        ("missing F0", drop("operating_point.F0"), "'operating_point.F0'"),
        ("missing shaping key", put("discrete.shaping", {"rate_F": 1.0}), "shaping.rate_x"),
        ("rest float", put("discrete.friction_comp", {"F_s": 1, "x_lsb": 1e-4, "k_qa": 1,
                                                      "k_qb": 1, "g": 1, "rest": 25.0}),
         "friction_comp.rest = 25.0: expected an integer"),
        ("B short", put("discrete.B", [[0.0] * 4] * 10), "discrete.B has shape (10, 4)"),
        ("C wide", put("discrete.C", [[0.0] * 12] * 2), "discrete.C has shape (2, 12)"),
        ("A ragged", put("discrete.A", [[0.0] * 11] * 10 + [[0.0]]), "discrete.A has rows"),
        ("D text", put("discrete.D", [[0.0, 1.0, "2", 0.0], [0.0] * 4]), "discrete.D[0][2]"),
        ("L nan", put("discrete.L", [[float("nan"), 0.0]] + [[0.0, 0.0]] * 10), "discrete.L[0][0]"),
        ("A inf", put("discrete.A", [[float("inf")] * 11] * 11), "discrete.A[0][0] = inf"),
        ("Ts zero", put("discrete.Ts", 0), "discrete.Ts = 0.0"),
        ("method", put("discrete.method", "foh"), "discrete.method = 'foh'"),
        ("aw text", put("discrete.anti_windup", "yes"), "discrete.anti_windup"),
        ("L without aw", put("discrete.L", [[1.0, 0.0]] * 11), "discrete.L is nonzero"),
        ("inputs", put("inputs", ["F", "x"]), "inputs = ['F', 'x']"),
        ("lsb", put("converters.F_lsb", -1.0), "converters.F_lsb = -1.0"),
        ("top", put("converters.da_top", 40.95), "converters.da_top = 40.95"),
        ("bad friction", put("discrete.friction_comp", {"F_s": -1, "x_lsb": 1e-4, "k_qa": 1,
                                                        "k_qb": 1, "g": 1}), "F_s = -1"),
    ]  # fmt: skip


@pytest.mark.parametrize(("label", "spoil", "needle"), _refusals(), ids=lambda v: str(v)[:20])
def test_a_spoiled_file_is_refused_in_one_line_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], label: str, spoil: Any, needle: str
) -> None:
    d = _doc("proposed", False, False, False)
    spoil(d)
    path = tmp_path / "c.json"
    # NaN and inf are written as JSON's non-standard tokens, which Python's json reads
    path.write_text(json.dumps(d), encoding="utf-8")
    with pytest.raises(ParameterError) as exc:
        load_controller(path)
    assert needle in str(exc.value) and "\n" not in str(exc.value), label
    code = main(["run", "--fast", "--scenario", "fig8a", "--duration", "0.05",
                 "--controller-file", str(path), "--out", str(tmp_path / "run")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("text", "needle"),
    [("{not json", "is not readable JSON"), ("[1, 2]", "the file must be a JSON object")],
)
def test_a_file_that_is_not_a_controller_object_is_refused(
    tmp_path: Path, text: str, needle: str
) -> None:
    path = tmp_path / "c.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ParameterError, match=needle):
        read_controller_file(path)
    with pytest.raises(ParameterError, match="not found"):
        read_controller_file(tmp_path / "missing.json")


def test_a_controller_json_of_the_previous_format_is_refused_with_what_to_do(
    tmp_path: Path,
) -> None:
    """Run directories written before the schema held ``StateSpaceController.to_dict``:
    no operating point, so no controller can be rebuilt from them alone."""
    path = write_json(tmp_path / "controller.json", build_controller(RIG, "proposed").to_dict())
    with pytest.raises(ParameterError, match="missing key 'schema'.*design --export"):
        load_controller(path)


def test_run_refuses_a_file_for_another_rig_and_options_it_replaces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_json(tmp_path / "c.json", _doc("p", False, False, False))
    other = tmp_path / "rig.toml"
    other.write_text(rig_to_toml(RIG.with_overrides(timing={"Ts": 0.002})), encoding="utf-8")
    base = ["run", "--fast", "--scenario", "fig8a", "--duration", "0.05",
            "--controller-file", str(path), "--out", str(tmp_path / "run")]  # fmt: skip
    assert main([*base, "--rig", str(other)]) == 2
    err = capsys.readouterr().err
    assert "discrete.Ts = 0.001 differs from the rig's [timing] Ts" in err
    for extra in (["--anti-windup"], ["--controller", "proposed"], ["--method=zoh"]):
        assert main([*base, *extra]) == 2
        assert f"drop {extra[0].split('=')[0]}" in capsys.readouterr().err


def test_run_with_a_controller_file_is_the_run_with_the_controller_it_came_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """design --export, then run --controller-file: the log equals the run with the same
    controller chosen by name, and controller.json is the exported file."""
    path = tmp_path / "c.json"
    opts = ["--controller", "proposed", "--anti-windup", "--shape-refs"]
    assert main(["design", *opts, "--export", str(path)]) == 0
    common = ["run", "--fast", "--scenario", "fig8a", "--duration", "0.8"]
    assert main([*common, "--controller-file", str(path), "--out", str(tmp_path / "a")]) == 0
    assert main([*common, *opts, "--out", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    a = np.loadtxt(tmp_path / "a" / "log.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "b" / "log.csv", delimiter=",", skiprows=1)
    cols = slice(0, 13)  # every column but the timing ones
    np.testing.assert_array_equal(a[:, cols], b[:, cols])
    exported = read_json(path)
    written = read_json(tmp_path / "a" / "controller.json")
    assert written == exported
    man = read_json(tmp_path / "a" / "manifest.json")
    assert man["controller_file"] == str(path) and man["anti_windup"] is True
    # and the run made by name wrote a controller file too, of the same controller
    again = read_controller_file(tmp_path / "b" / "controller.json")
    np.testing.assert_array_equal(again.A, np.array(exported["discrete"]["A"]))
