"""``pneutrack design``: the derived quantities and transfer functions; JSON export."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pneutrack.commands._common import add_controller, add_design_overrides, add_rig, load_rig_args

if TYPE_CHECKING:
    from pneutrack.params import RigParams

NAME = "design"
HELP = "print the controller design (Eqs. 17-31) and optionally export it as JSON"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_rig(p)
    add_controller(p, default="proposed")
    add_design_overrides(p)
    p.add_argument("--export", metavar="FILE", help="write the design as JSON to FILE")


def run(args: argparse.Namespace) -> int:
    import sys

    from pneutrack.discrete import export_design
    from pneutrack.results import write_json

    rig = load_rig_args(args)
    print(describe_design(rig, args.controller))
    if args.export:
        data = export_design(rig, args.controller, method=args.method, anti_windup=args.anti_windup)
        write_json(args.export, data)
        print(f"exported {args.controller} to {args.export}", file=sys.stderr)
    return 0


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
