"""``pneutrack design``: the derived quantities, transfer functions and robustness; JSON export."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pneutrack._types import JsonDict
from pneutrack.commands._common import add_controller, add_design_overrides, add_rig, load_rig_args

if TYPE_CHECKING:
    from pneutrack.params import RigParams
    from pneutrack.robustness import DiskMargin, Interaction, Robustness, Side

NAME = "design"
HELP = "print the controller design (Eqs. 17-31) and its robustness; export it as JSON"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_rig(p)
    add_controller(p, default="proposed")
    add_design_overrides(p)
    p.add_argument(
        "--export",
        metavar="FILE",
        help="write the controller file (docs/controller-file.md; read by run --controller-file "
        "and export --format c) to FILE, with the design's robustness added",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the design as JSON (what --export writes) instead of the text",
    )
    p.add_argument(
        "--figures",
        metavar="DIR",
        help="write DIR/robustness.png: Bode plot of each channel's loop and the singular "
        "values of S and T at the plant input, with H(s) and with the virtual rig",
    )


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from pneutrack.results import write_json

    if args.figures is not None and not args.figures:
        from pneutrack.errors import ParameterError

        raise ParameterError("--figures '': give a directory")
    if args.friction_comp:
        from pneutrack.discrete import check_friction_comp

        check_friction_comp(args.controller)
    rig = load_rig_args(args)
    data = None
    if args.json or args.export:
        data = design_export(
            rig, args.controller, args.method, args.anti_windup, args.shape_refs,
            args.friction_comp,
        )  # fmt: skip
    if args.json:
        print(json.dumps(data, indent=2, allow_nan=False))
    else:
        print(describe_design(rig, args.controller))
        print(describe_robustness(rig, args.controller))
    if args.export:
        write_json(args.export, data)
        print(f"exported {args.controller} to {args.export}", file=sys.stderr)
    if args.figures is not None:
        path = write_robustness_figure(rig, args.controller, args.figures)
        print(f"wrote {path}", file=sys.stderr)
    return 0


def write_robustness_figure(rig: RigParams, name: str, out: str) -> str:
    """``out/robustness.png`` for controller ``name`` with H(s) and the virtual rig (if it
    has an operating point); returns the path written."""
    from pathlib import Path

    from pneutrack.design import design
    from pneutrack.report import figures as fg
    from pneutrack.robustness_curves import loop_responses

    responses = loop_responses(design(rig), [name])
    paths = fg.save(fg.robustness_figure(responses), Path(out) / "robustness")
    return str(paths["png"])


def describe_design(rig: RigParams, name: str = "proposed") -> str:
    """Human-readable summary: derived quantities and every transfer function of Section 4.

    What ``pneutrack design`` prints. SI units; s in rad/s.

    Raises
    ------
    DesignError
        Unknown name, or the design fails :func:`closed_loop_check`.
    """
    from pneutrack.design import design, realization_report
    from pneutrack.loops import closed_loop_check

    d = design(rig)
    chk = closed_loop_check(d, name)
    rep = realization_report(d, name)
    ch = ("a (force)", "b (position)")
    lines = [
        f"pneutrack design: controller {name!r}",
        "",
        "Derived quantities (SI)",
        f"  eta             = {d.eta:.6g} Pa/kg   (Eq. 11)",
        f"  K_E             = {d.K_E:.6g} N/m   (Eq. 11)",
        f"  eta k_p0        = {d.leak:.6g} rad/s   (leak pole of H, cancelled by Cn)",
        f"  beta            = {d.beta:.6g} rad/s   (Eq. 28)",
        f"  alpha           = {d.alpha:.6g} rad^3/s^3   (Eq. 28)",
        f"  alpha^(1/3)     = {d.c:.6g} rad/s   (Eq. 28)",
        f"  (3 alpha)^(1/3) = {d.c3:.6g} rad/s   (Eq. 29)",
        f"  omega_f         = {d.omega_f:.6g} rad/s   (Eq. 31)",
        "  h = [h2, h1, h0]         = [" + ", ".join(f"{v:.6g}" for v in d.h) + "]",
        "  g = [g4, g3, g2, g1, g0] = [" + ", ".join(f"{v:.6g}" for v in d.g) + "]",
        "",
        "Transfer functions (channel a: F/u_a loop, channel b: x/u_b loop)",
    ]
    for label, pair, eq in (
        ("Hm", d.Hm, "17, 28"),
        ("J", d.J, "29"),
        ("H_YR", d.H_YR, "31"),
        ("K", d.K, "25"),
        ("C1", d.C1, "27"),
        ("C2", d.C2, "27"),
    ):
        for k in range(2):
            lines.append(f"  {label + '_' + ch[k]:<19s} = {pair[k]}   (Eq. {eq})")
    lines.append(f"  {'C_f':<19s} = {d.C_f}   (Eq. 31)")
    for i in range(2):
        for j in range(2):
            lines.append(f"  {f'Cn{i + 1}{j + 1}':<19s} = {d.Cn[i][j]}   (Eq. 18)")
    lines += [
        "",
        f"Realization: order {rep.order} ({'minimal' if rep.minimal else 'NOT minimal'}, "
        f"PBH margin {rep.pbh_margin:.3g})",
        f"Closed loop with H(s): {chk.order_plant} + {chk.order_controller} states, "
        f"slowest pole real part {chk.max_real_pole:.6g} rad/s",
        f"Sampled at Ts = {rig.timing.Ts:g} s (tustin): spectral radius {chk.spectral_radius:.9f}, "
        f"step mismatch {chk.step_mismatch:.3g} of peak",
    ]
    return "\n".join(lines)


def _robustness_both(rig: RigParams, name: str) -> dict[str, Robustness | str]:
    """Robustness with H(s) and with the virtual rig's linearization (or why not)."""
    from pneutrack.design import design
    from pneutrack.errors import PneutrackError
    from pneutrack.robustness import robustness

    d = design(rig)
    out: dict[str, Robustness | str] = {"H": robustness(d, name, "H")}
    try:
        out["rig"] = robustness(d, name, "rig")
    except PneutrackError as exc:  # the rig file designs, but the virtual rig does not hold
        out["rig"] = f"no linearization of the virtual rig: {exc}"
    return out


def design_export(
    rig: RigParams,
    name: str,
    method: str,
    anti_windup: bool,
    shaping: bool = False,
    friction_comp: bool = False,
) -> JsonDict:
    """What ``--export`` writes and ``--json`` prints.

    The controller file of :func:`pneutrack.export.export_design` (``docs/controller-file.md``;
    readers ignore the extra key) and ``"robustness": {"H": ..., "rig": ...}``,
    each a :class:`pneutrack.robustness.Robustness` as a dict (``{"error": ...}`` when the
    virtual rig has no equilibrium).
    """
    from pneutrack.export import export_design

    data: JsonDict = export_design(
        rig, name, method=method, anti_windup=anti_windup, shaping=shaping,
        friction_comp=friction_comp,
    )  # fmt: skip
    data["robustness"] = {
        k: {"error": v} if isinstance(v, str) else v.to_dict()
        for k, v in _robustness_both(rig, name).items()
    }
    return data


def describe_robustness(rig: RigParams, name: str = "proposed") -> str:
    """The robustness section of ``pneutrack design``: with H(s) and with the virtual rig.

    Disk margins (skew 0) at the plant input and output, one channel at a time and all at
    once; sensitivity peaks; closed-loop poles; the interaction of flow-gain errors
    (:mod:`pneutrack.robustness`, ``docs/robustness.md``).
    """
    both = _robustness_both(rig, name)
    rH, rR = both["H"], both["rig"]
    assert not isinstance(rH, str)
    plants = [("H(s), Eq. 11", rH)] + ([] if isinstance(rR, str) else [("virtual rig", rR)])
    tables = [_rows(r) for _, r in plants]
    lines = [
        "",
        f"Robustness of {name!r}: disk margins (skew 0) +-gain, +-phase @ rad/s",
        f"  {'':26}" + "".join(f"{lab:<34}" for lab, _ in plants),
    ]
    for k, (lab, _) in enumerate(tables[0]):
        lines.append(f"  {lab:<26}" + "".join(f"{t[k][1]:<34}" for t in tables))
    lines.append("  sigma at the output with y in volts of P command (K_PF F, K_PX x)")
    if isinstance(rR, str):
        lines.append(f"  virtual rig: {rR}")
    lines += [
        "",
        "Interaction with flow-gain errors, controller designed on the nominal k_qa, k_qb:",
        f"  peak |x| [mm] for a {rH.force_step:g} N F_ref step / peak |F| [N] for a "
        f"{rH.position_step:g} m x_ref step",
    ]
    for lab, r in plants:
        lines.append(f"  {lab:<14}{'k_qa':>16}{'k_qb':>16}{'k_qa up, k_qb down':>22}")
        lines.append(f"  {'nominal':<14}{_cell(r.decoupling[0]):>16}")
        for e in sorted({row.error for row in r.decoupling[1:]}):
            cells = [
                next(row for row in r.decoupling if row.gain == g and row.error == e)
                for g in ("k_qa", "k_qb", "k_qa/k_qb")
            ]
            lines.append(
                f"  {f'{100 * e:+.0f} %':<14}{_cell(cells[0]):>16}{_cell(cells[1]):>16}"
                f"{_cell(cells[2]):>22}"
            )
    return "\n".join(line.rstrip() for line in lines)


def _rows(r: Robustness) -> list[tuple[str, str]]:
    """(label, cell) of the robustness table for one plant."""
    out: list[tuple[str, str]] = []
    for side in (r.input, r.output):
        where = "input u" if side.where == "input" else "output y"
        out.append((f"{where}, all at once", _margin(side.simultaneous)))
        out += [
            (f"{where}, {ch} alone", _margin(m))
            for ch, m in zip(side.channels, side.loop_at_a_time, strict=True)
        ]
    out += [(f"peak sigma S, T at {side.where}", _sigmas(side)) for side in (r.input, r.output)]
    out.append(("closed-loop poles", _poles(r)))
    return out


def _margin(m: DiskMargin) -> str:
    gain = "inf" if m.gain_db is None else f"{m.gain_db:.2f}"
    return f"+-{gain} dB +-{m.phase_deg:.1f} deg @ {m.omega:.3g}"


def _sigmas(s: Side) -> str:
    S, T = s.sigma_S, s.sigma_T
    return f"{S.value:.3f} @ {S.omega:.3g}, {T.value:.3f} @ {T.omega:.3g}"


def _poles(r: Robustness) -> str:
    return f"{len(r.poles)}, max Re {r.max_real_pole:.4g}, " + (
        "stable" if r.stable else "UNSTABLE"
    )


def _cell(row: Interaction) -> str:
    if row.x_peak is None or row.F_peak is None:
        return "unstable"
    return f"{1e3 * row.x_peak:.3f} / {row.F_peak:.2f}"
