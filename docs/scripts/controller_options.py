"""Measure each controller option alone and together on the virtual rig (docs table).

    python docs/scripts/controller_options.py            # Table 1's rig
    python docs/scripts/controller_options.py --friction 2   # F_c and F_s doubled

Prints the markdown table of docs/controller-options.md: for the proposed controller
with each option alone and all three together, the Fig. 8 steps (overshoot,
steady error statistics over the scenario's steady window, valve saturation), the
single-channel halves of the Fig. 7/8 steps (interaction), and the Fig. 10 sines (whole-run
RMS). Metrics are the reproduction's own (pneutrack.metrics); seed 0.
"""

from __future__ import annotations

import argparse
import time

from pneutrack.discrete import build_controller
from pneutrack.metrics import run_metrics
from pneutrack.metrics.records import RunMetrics
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.reproduce.planning import interaction_scenarios
from pneutrack.scenarios import Scenario, load_scenario
from pneutrack.sim import simulate

OPTIONS = (
    ("paper (all off)", False, False, False),
    ("--anti-windup", True, False, False),
    ("--shape-refs", False, True, False),
    ("--friction-comp", False, False, True),
    ("all three", True, True, True),
)


def _f(v: float | None) -> float:
    """A statistic that must exist (a run without samples in its window is a bug here)."""
    if v is None:
        raise ValueError("statistic over no sample")
    return float(v)


def measure(
    rig: RigParams, anti_windup: bool, shaping: bool, friction_comp: bool, estimate: float = 1.0
) -> dict[str, float]:
    """The table's column of one option set; the controller's rig file has its breakaway
    force F_s scaled by ``estimate`` (what friction compensation is sized from)."""
    ctrl_rig = rig.with_overrides(friction={"F_s": rig.friction.F_s * estimate})
    plant = make_plant(rig, "rig")
    out: dict[str, float] = {}
    u_max = rig.valve.u_max

    def run(scenario: str | Scenario) -> RunMetrics:
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        ctrl = build_controller(
            ctrl_rig, "proposed", anti_windup=anti_windup, shaping=shaping,
            friction_comp=friction_comp,
        )  # fmt: skip
        res = simulate(plant, ctrl, sc.references(rig), seed=0)
        return run_metrics(
            res, steps=sc.steps, steady=sc.steady, scenario=sc.name,
            controller="proposed", plant="rig", u_max=u_max,
        )  # fmt: skip

    for name in ("fig8a", "fig8b"):
        m = run(name)
        os_F = max(s.overshoot_pct for s in m.steps if s.channel == "F")
        os_x = max(s.overshoot_pct for s in m.steps if s.channel == "x")
        st = m.steady
        out[f"{name} os F %"] = os_F
        out[f"{name} os x %"] = os_x
        out[f"{name} std e_x mm"] = 1e3 * _f(st.of("e_x").std)
        out[f"{name} mean e_x mm"] = 1e3 * _f(st.of("e_x").mean)
        out[f"{name} std e_f N"] = _f(st.of("e_f").std)
        out[f"{name} mean e_f N"] = _f(st.of("e_f").mean)
        out[f"{name} RMS e_f N"] = _f(m.whole.of("e_f").rms)
        out[f"{name} RMS e_x mm"] = 1e3 * _f(m.whole.of("e_x").rms)
        out[f"{name} sat u_b %"] = 100 * m.saturation.u_b
    F_only, x_only = interaction_scenarios(load_scenario("fig8a"))
    out["x moved by a 500 N step alone, mm"] = 1e3 * _f(run(F_only).whole.of("e_x").max_abs)
    out["F moved by a 0.05 m step alone, N"] = _f(run(x_only).whole.of("e_f").max_abs)
    for name in ("fig10a", "fig10b"):
        m = run(name)
        out[f"{name} RMS e_f N"] = _f(m.whole.of("e_f").rms)
        out[f"{name} RMS e_x mm"] = 1e3 * _f(m.whole.of("e_x").rms)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--friction", type=float, default=1.0, help="scale F_c and F_s by this")
    ap.add_argument(
        "--estimate", type=float, default=1.0,
        help="scale the controller's F_s estimate by this (friction compensation's sizing)",
    )  # fmt: skip
    args = ap.parse_args()
    rig = RigParams()
    if args.friction != 1.0:
        rig = rig.with_overrides(
            paper={"F_c": rig.paper.F_c * args.friction},
            friction={"F_s": rig.friction.F_s * args.friction},
        )
    t0 = time.perf_counter()
    cols = [measure(rig, aw, sh, fc, args.estimate) for _, aw, sh, fc in OPTIONS]
    print(
        f"rig: F_c = {rig.paper.F_c:g} N, F_s = {rig.friction.F_s:g} N; proposed controller; "
        f"F_s estimate x {args.estimate:g}\n"
    )
    print("| quantity | " + " | ".join(label for label, *_ in OPTIONS) + " |")
    print("|---|" + "---|" * len(OPTIONS))
    for key in cols[0]:
        print(f"| {key} | " + " | ".join(f"{c[key]:.3g}" for c in cols) + " |")
    print(f"\n({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
