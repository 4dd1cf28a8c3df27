"""Figure cost: a run's figure and a scenario's overlay, from data to PNG bytes.

Run:  python benchmarks/bench_figures.py [--repeats N]

The reproduction draws 48 figures (34 runs, 10 overlays, 4 study and design figures):
they were 90 % of its CPU time. This prints, for fig8a on the virtual rig (the three
paper controllers) and for two of the design's frequency figures, the median time of

- building the figure (``report.figures.run_figure`` / ``overlay_figure``),
- drawing it and encoding the palette PNG with today's ``report.figures.render``,
- the same with the baseline render kept here, the one before this benchmark existed:
  ``savefig`` to an RGBA PNG, decoded again by Pillow, quantized, re-encoded with
  ``optimize=True``, and on a logarithmic frequency axis matplotlib's eight minor ticks
  per decade (now two, at 2 and 5),

and the ratio baseline / now, both measured in this run, alternating figure by figure.
The PNG sizes are printed too (the baseline's ``optimize`` bought 16 % fewer bytes).
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from collections.abc import Callable
from typing import Any


def baseline_render(fig: Any) -> bytes:
    """The PNG path before this benchmark: RGBA PNG, decoded, quantized, re-encoded; and a
    log x axis with matplotlib's default minor ticks (eight per decade)."""
    from matplotlib.ticker import LogLocator
    from PIL import Image

    from pneutrack.report.figures import _DPI, PNG_COLORS

    for ax in fig.axes:
        if ax.get_xscale() == "log":
            ax.xaxis.set_minor_locator(LogLocator(subs="auto"))

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    with Image.open(io.BytesIO(buf.getvalue())) as im:
        pal = im.convert("RGB").quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE)
    out = io.BytesIO()
    pal.save(out, format="PNG", optimize=True)
    return out.getvalue()


def runs() -> dict[str, Any]:
    from pneutrack.discrete import build_controller
    from pneutrack.params import RigParams
    from pneutrack.plant import make_plant
    from pneutrack.scenarios import load_scenario
    from pneutrack.sim import simulate

    rig = RigParams()
    sc = load_scenario("fig8a", rig)
    plant = make_plant(rig, "rig")
    refs = sc.references(rig)
    out = {}
    for name in ("p", "noninteracting", "proposed"):
        out[name] = simulate(plant, build_controller(rig, name), refs, seed=0)
    return out


def frequency_responses() -> tuple[Any, Any]:
    """The three paper controllers' frequency responses and broken loops (Table 1)."""
    import numpy as np

    from pneutrack.design import design
    from pneutrack.loops import frequency_response
    from pneutrack.params import RigParams
    from pneutrack.robustness_curves import loop_responses

    d = design(RigParams())
    names = ["p", "noninteracting", "proposed"]
    w = np.logspace(-1, 3, 300)
    return [frequency_response(d, c, w) for c in names], loop_responses(d, names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    from pneutrack.report import figures as fg

    results = runs()
    frs, loops = frequency_responses()
    figures: dict[str, Callable[[], Any]] = {
        "run figure (6 panels)": lambda: fg.run_figure(
            results["proposed"],
            title="fig8a",
            controller="proposed",
            steady=[(3.0, 5.0)],
            u_max=5.0,
        ),  # fmt: skip
        "overlay (6 panels, 3 controllers)": lambda: fg.overlay_figure(
            results, title="fig8a", steady=[(3.0, 5.0)]
        ),
        "controllers (4 log-frequency panels)": lambda: fg.controller_figure(frs),
        "robustness (4 log-frequency panels)": lambda: fg.robustness_figure(loops),
    }
    print(f"medians of {a.repeats}; seconds per figure")
    print(f"{'figure':<36s} {'build':>7s} {'base':>7s} {'now':>7s} {'ratio':>6s}  PNG kB base/now")
    for label, make in figures.items():
        make()  # warm-up: fonts, imports
        build, base, now = [], [], []
        sizes = (0, 0)
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            fig = make()
            t1 = time.perf_counter()
            b = baseline_render(fig)
            t2 = time.perf_counter()
            fig = make()
            t3 = time.perf_counter()
            n = fg.render(fig, ("png",))["png"]
            t4 = time.perf_counter()
            build.append(t1 - t0)
            base.append(t2 - t1)
            now.append(t4 - t3)
            sizes = (len(b), len(n))
        mb, mo, mn = (statistics.median(x) for x in (build, base, now))
        print(
            f"{label:<36s} {mb:7.3f} {mo:7.3f} {mn:7.3f} {(mb + mo) / (mb + mn):6.2f}"
            f"  {sizes[0] / 1e3:.0f}/{sizes[1] / 1e3:.0f}"
        )
    print("ratio: (build + base) / (build + now)")


if __name__ == "__main__":
    main()
