"""The tuning page: a Bokeh document per browser session (``pneutrack tune``).

Each page gets its own document, its own :class:`~pneutrack.tune.model.Setting` and its own
data sources, so two pages open at once share nothing. A slider acts when it is released
(``value_throttled``); the field beside it takes a typed value, refused with a message in
the page when it is not a number or outside the slider's range. Every change runs
:func:`~pneutrack.tune.model.evaluate` (about 50 ms for a 5 s scenario) and replaces the
data of the plots: F and x against their references, the errors, the valve commands with
the ±u_max band, each valve's loop gain (Bode magnitude and phase with H(s)), the
closed-loop poles, and a readout of the reproduction's metrics and the disk margins.

The named data sources (``response``, ``bode``, ``poles``) and divs (``readout``,
``message``) are what the browser test reads.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from pneutrack._types import CONTROLLERS
from pneutrack.errors import ParameterError
from pneutrack.params import RigParams, rig_to_toml
from pneutrack.results import atomic_write_text
from pneutrack.scenarios import SCENARIOS, load_scenario
from pneutrack.tune.model import RANGES, Evaluation, Setting, evaluate, saved_rig

__all__ = ["make_document", "CONTROLS"]

CONTROLS = (
    ("K_PF", "K_PF [V/N]", 0.0005), ("K_PX", "K_PX [V/m]", 5.0), ("omega_f", "ω_f [rad/s]", 1.0),
    ("J_factor_F", "J bandwidth factor, force (paper: 3)", 0.1),
    ("J_factor_x", "J bandwidth factor, position (paper: 3)", 0.1),
    ("F_c", "plant: Coulomb friction F_c [N]", 1.0), ("F_s", "plant: breakaway F_s [N]", 1.0),
    ("bandwidth_hz", "plant: valve bandwidth [Hz]", 5.0),
    ("k_qa_ratio", "plant k_qa / design k_qa", 0.01),
    ("k_qb_ratio", "plant k_qb / design k_qb", 0.01),
)  # fmt: skip
"""The numeric controls: setting field, label, slider step."""

OPTIONS = (("anti_windup", "anti-windup"), ("shape_refs", "reference shaping"),
           ("friction_comp", "friction compensation"))  # fmt: skip
"""The controller options beyond the paper (off: the paper's controller)."""


def _readout(ev: Evaluation) -> str:
    """The metrics and margins as a small HTML table."""
    m = ev.metrics
    if m is None:
        return ""

    def f(v: float | None, scale: float, unit: str, digits: int = 3) -> str:
        return "–" if v is None or not math.isfinite(v) else f"{scale * v:.{digits}g} {unit}"

    def step(ch: str, attr: str, scale: float, unit: str) -> str:
        vals = [getattr(st, attr) for st in m.steps if st.channel == ch]
        vals = [v for v in vals if v is not None]
        return f(max(vals), scale, unit) if vals else "–"

    st, wh, cross, sat = m.steady, m.whole, m.interaction.cross_max_abs, m.saturation
    rows = [
        ("steady mean / std e_x", f(st.e_x.mean, 1e3, "mm") + " / " + f(st.e_x.std, 1e3, "mm")),
        ("steady mean / std e_f", f(st.e_f.mean, 1, "N") + " / " + f(st.e_f.std, 1, "N")),
        ("RMS e_x / e_f", f(wh.e_x.rms, 1e3, "mm") + " / " + f(wh.e_f.rms, 1, "N")),
        ("overshoot x / F", step("x", "overshoot_pct", 1, "%") + " / "
         + step("F", "overshoot_pct", 1, "%")),
        ("settling x / F", step("x", "settling_time", 1, "s") + " / "
         + step("F", "settling_time", 1, "s")),
        ("interaction: F during x steps / x during F steps",
         f(cross.e_f, 1, "N") + " / " + f(cross.e_x, 1e3, "mm")),
        ("saturated u_a / u_b", f"{100 * sat.u_a:.1f} % / {100 * sat.u_b:.1f} %"),
    ]  # fmt: skip
    if ev.margins is not None:
        sim = ev.margins.simultaneous
        rows.append(("disk margin at the plant input (both valves, H(s))", str(sim)))
        rows += [
            (f"  {ch} alone", str(dm))
            for ch, dm in zip(ev.margins.channels, ev.margins.loop_at_a_time, strict=True)
        ]
    if ev.poles is not None and ev.poles.size:
        rows.append(("slowest closed-loop pole (H(s))", f"{float(np.max(ev.poles.real)):.3g} 1/s"))
    rows.append(("computed in", f"{1e3 * ev.seconds:.0f} ms"))
    cells = "".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td></tr>" for a, b in rows)
    return f"<table>{cells}</table>"


def make_document(doc: Any, rig: RigParams, scenario: str, save_dir: Path) -> None:
    """Build one session's page into the Bokeh ``doc``."""
    from bokeh.layouts import column, row
    from bokeh.models import (
        Button,
        CheckboxGroup,
        ColumnDataSource,
        Div,
        Select,
        Slider,
        TextInput,
    )  # fmt: skip
    from bokeh.plotting import figure

    state: dict[str, Setting] = {"setting": Setting.of(rig, scenario)}
    scenarios = {n: load_scenario(n) for n in SCENARIOS}
    if scenario not in scenarios:
        scenarios[scenario] = load_scenario(scenario)
    resp = ColumnDataSource(name="response", data={k: [] for k in (
        "t", "F_ref", "x_ref", "F", "x", "e_F", "e_x", "u_a", "u_b")})  # fmt: skip
    bode = ColumnDataSource(name="bode", data={k: [] for k in (
        "w", "mag_a", "mag_b", "phase_a", "phase_b")})  # fmt: skip
    poles = ColumnDataSource(name="poles", data={"re": [], "im": []})
    band = ColumnDataSource(name="band", data={"t": [], "lo": [], "hi": []})
    readout = Div(name="readout", width=560)
    message = Div(name="message", width=560)

    def plot(title: str, y: str, height: int = 200, **kw: Any) -> Any:
        p = figure(
            title=title,
            height=height,
            width=560,
            y_axis_label=y,
            tools="pan,wheel_zoom,box_zoom,reset",
            **kw,
        )
        p.toolbar.logo = None
        return p

    pF = plot("force: reference (black) and response", "F [N]")
    pF.line("t", "F_ref", source=resp, color="black")
    pF.line("t", "F", source=resp, color="#1b9e77", line_dash="dashed")
    px = plot("position: reference (black) and response", "x [mm]", x_range=pF.x_range)
    px.line("t", "x_ref", source=resp, color="black")
    px.line("t", "x", source=resp, color="#d95f02", line_dash="dashed")
    pe = plot("errors: e_F [N] (green), e_x [mm] (orange)", "e", x_range=pF.x_range)
    pe.line("t", "e_F", source=resp, color="#1b9e77")
    pe.line("t", "e_x", source=resp, color="#d95f02")
    pu = plot("valve commands against ±u_max", "u [V]", x_range=pF.x_range)
    pu.varea("t", "lo", "hi", source=band, fill_color="#eeeeee")
    pu.line("t", "u_a", source=resp, color="#7570b3", legend_label="u_a")
    pu.line("t", "u_b", source=resp, color="#e7298a", legend_label="u_b")
    pb = plot("loop gains broken at each valve (plant input) with H(s): magnitude",
              "|L| [dB]", x_axis_type="log")  # fmt: skip
    pb.line("w", "mag_a", source=bode, color="#7570b3", legend_label="u_a loop")
    pb.line("w", "mag_b", source=bode, color="#e7298a", legend_label="u_b loop", line_dash="dashed")
    pp = plot("phase", "∠L [deg]", x_axis_type="log", x_range=pb.x_range)
    pp.line("w", "phase_a", source=bode, color="#7570b3")
    pp.line("w", "phase_b", source=bode, color="#e7298a", line_dash="dashed")
    ppo = plot("closed-loop poles with H(s)", "Im [rad/s]", height=260, x_axis_label="Re [1/s]")
    ppo.scatter("re", "im", source=poles, size=6, marker="x", color="black")
    for p in (pF, px, pe, pu):
        p.xaxis.axis_label = "t [s]"

    def show(ev: Evaluation) -> None:
        if ev.error:
            message.text = f'<b style="color:#b00">Not run:</b> {html.escape(ev.error)}'
            return
        assert ev.t is not None and ev.F is not None and ev.x is not None
        assert (
            ev.F_ref is not None
            and ev.x_ref is not None
            and ev.u_a is not None
            and ev.u_b is not None
        )
        resp.data = {
            "t": ev.t, "F_ref": ev.F_ref, "x_ref": 1e3 * ev.x_ref, "F": ev.F, "x": 1e3 * ev.x,
            "e_F": ev.F_ref - ev.F, "e_x": 1e3 * (ev.x_ref - ev.x), "u_a": ev.u_a, "u_b": ev.u_b,
        }  # fmt: skip
        band.data = {"t": [ev.t[0], ev.t[-1]], "lo": [-ev.u_max] * 2, "hi": [ev.u_max] * 2}
        if ev.loop is not None:
            from pneutrack.tune.model import OMEGA

            mag = 20 * np.log10(np.abs(ev.loop))
            ph = np.degrees(np.unwrap(np.angle(ev.loop), axis=0))
            bode.data = {"w": OMEGA, "mag_a": mag[:, 0], "mag_b": mag[:, 1],
                         "phase_a": ph[:, 0], "phase_b": ph[:, 1]}  # fmt: skip
        if ev.poles is not None:
            poles.data = {"re": ev.poles.real, "im": ev.poles.imag}
        readout.text = _readout(ev)
        note = ""
        if ev.diverged:
            note = f'<b style="color:#b00">The run stopped early:</b> {html.escape(ev.diverged)}. '
        message.text = note

    def update() -> None:
        s = state["setting"]
        show(evaluate(rig, s, scenarios[s.scenario]))

    sliders: dict[str, Slider] = {}
    fields_: dict[str, TextInput] = {}
    s0 = state["setting"]

    def set_value(name: str, value: float) -> bool:
        try:
            state["setting"] = state["setting"].with_value(name, value)
        except ParameterError as exc:
            message.text = f'<b style="color:#b00">Refused:</b> {html.escape(str(exc))}'
            fields_[name].value = f"{getattr(state['setting'], name):g}"
            return False
        return True

    for name, label, step in CONTROLS:
        lo, hi = RANGES[name]
        v = getattr(s0, name)
        sl = Slider(start=lo, end=hi, value=min(max(v, lo), hi), step=step, title=label,
                    name=f"slider-{name}", css_classes=[f"pt-slider-{name}"], width=360,
                    format="0[.][0000]")  # fmt: skip
        tx = TextInput(value=f"{v:g}", name=f"field-{name}", css_classes=[f"pt-field-{name}"],
                       width=110)  # fmt: skip

        def on_slide(attr: str, old: Any, new: Any, name: str = name) -> None:
            if set_value(name, float(new)):
                fields_[name].value = f"{float(new):g}"
                update()

        def on_type(attr: str, old: Any, new: Any, name: str = name) -> None:
            try:
                value = float(new)
            except ValueError:
                message.text = (f'<b style="color:#b00">Refused:</b> {html.escape(name)} = '
                                f"{html.escape(repr(new))} is not a number")  # fmt: skip
                fields_[name].value = f"{getattr(state['setting'], name):g}"
                return
            if value == getattr(state["setting"], name):
                return
            if set_value(name, value):
                sliders[name].value = value
                update()

        sl.on_change("value_throttled", on_slide)
        tx.on_change("value", on_type)
        sliders[name], fields_[name] = sl, tx

    ctrl = Select(
        title="controller", value=s0.controller, options=list(CONTROLLERS), name="controller"
    )
    scen = Select(title="scenario", value=s0.scenario, options=list(scenarios), name="scenario")
    opts = CheckboxGroup(labels=[lab for _, lab in OPTIONS], active=[], name="options")

    def on_choice(attr: str, old: Any, new: Any) -> None:
        from dataclasses import replace

        on = {key: i in opts.active for i, (key, _) in enumerate(OPTIONS)}
        state["setting"] = replace(
            state["setting"], controller=ctrl.value, scenario=scen.value, **on
        )
        update()

    ctrl.on_change("value", on_choice)
    scen.on_change("value", on_choice)
    opts.on_change("active", on_choice)

    path = TextInput(title="rig file to save (in the directory pneutrack tune runs in)",
                     value="tuned-rig.toml", name="save-path", css_classes=["pt-save-path"],
                     width=360)  # fmt: skip
    save = Button(label="Save rig file", name="save", button_type="primary", width=140,
                  css_classes=["pt-save"])  # fmt: skip

    def on_save() -> None:
        name = path.value.strip()
        target = (save_dir / name).resolve()
        if not name or Path(name).name != name or not name.endswith(".toml"):
            message.text = ('<b style="color:#b00">Refused:</b> give a file name ending in '
                            ".toml, without a directory")  # fmt: skip
            return
        s = state["setting"]
        atomic_write_text(target, rig_to_toml(saved_rig(rig, s)))
        extra = ""
        if s.k_qa_ratio != 1.0 or s.k_qb_ratio != 1.0:
            extra = (" The flow-gain mismatch is not in the file (a rig file has one k_qa and "
                     "one k_qb: the design's).")  # fmt: skip
        message.text = (
            f"Wrote {html.escape(str(target))}. <code>pneutrack simulate --rig {html.escape(name)} "
            f"--scenario {html.escape(s.scenario)} --controller {html.escape(s.controller)}</code>"
            f" reproduces this page's run.{extra}"
        )

    save.on_click(on_save)
    controls = column(
        Div(text="<h2>pneutrack tune</h2><p>Sliders act on release; a value may be typed in "
                 "the field beside each. Controller options beyond the paper are off by "
                 "default.</p>", width=500),  # fmt: skip
        ctrl, opts, scen,
        *(row(sliders[n], fields_[n]) for n, _, _ in CONTROLS),
        row(path, save),
        message, readout,
    )  # fmt: skip
    for p in (pu, pb):
        p.legend.location = "top_right"
    plots = column(pF, px, pe, pu, pb, pp, ppo)
    doc.add_root(row(controls, plots))
    doc.title = "pneutrack tune"
    update()
