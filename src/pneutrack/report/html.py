"""Self-contained HTML report of a reproduction.

One file: inline CSS, figures embedded as ``data:image/png;base64`` URIs, no external
resource of any kind (a Content-Security-Policy meta tag forbids every fetch but data:
images), readable offline and on a phone (viewport meta, fluid images, scrolling tables).
A small inline script marks each figure ``data-loaded="1"`` once it has decoded with a
non-zero natural width, and sets ``data-images-ok`` / ``data-images-total`` on ``<body>``,
so a headless browser can check that every figure is displayed.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from pathlib import Path

from pneutrack import __version__
from pneutrack.report.beyond import NOT_IN_VERDICT, beyond_lines
from pneutrack.report.evidence import written_once
from pneutrack.report.friction_study import FRICTION_HEADER, FRICTION_NOTE, friction_rows
from pneutrack.report.markdown import (
    HEADER,
    INTERACTION_HEADER,
    INVARIANCE_HEADER,
    VERDICT_MARK,
    beyond_note,
    interaction_base,
    interaction_rows,
    invariance_rows,
    metrics_rows,
)
from pneutrack.report.summary import BEYOND, Claim, ReproduceSummary, RunRecord, row_label
from pneutrack.results import atomic_write_text

__all__ = ["document", "png_figure", "render_html", "table", "write_html"]

# fmt: off
_CSS = """
:root { --fg:#1d1d1f; --muted:#5f6368; --line:#e3e3e3; --ok:#1b7f4b; --bad:#b3261e; --part:#a86b00; }
* { box-sizing: border-box; }
body { font: 16px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg);
       margin: 0 auto; max-width: 1100px; padding: 0 16px 48px; }
h1 { font-size: 1.6rem; margin: 24px 0 8px; } h2 { font-size: 1.25rem; margin-top: 36px;
     border-bottom: 1px solid var(--line); padding-bottom: 4px; } h3 { font-size: 1.05rem; }
p, li { max-width: 75ch; } .muted { color: var(--muted); font-size: .92rem; }
figure { margin: 16px 0; } figure img { display: block; width: 100%; height: auto;
     border: 1px solid var(--line); border-radius: 6px; background: #fff; }
figcaption { color: var(--muted); font-size: .9rem; margin-top: 4px; }
.scroll { overflow-x: auto; -webkit-overflow-scrolling: touch; }
table { border-collapse: collapse; font-size: .85rem; white-space: nowrap; }
th, td { border-bottom: 1px solid var(--line); padding: 4px 8px; text-align: right; }
th { background: #f6f6f6; position: sticky; top: 0; white-space: normal; vertical-align: bottom; min-width: 4.5em; }
td:nth-child(2) { white-space: normal; min-width: 9em; } td:nth-child(-n+2), th:nth-child(-n+2) { text-align: left; }
.claim { border: 1px solid var(--line); border-left: 6px solid var(--muted); border-radius: 6px;
         padding: 8px 14px; margin: 14px 0; }
.claim.agrees { border-left-color: var(--ok); } .claim.disagrees { border-left-color: var(--bad); }
.claim.partly, .claim.indeterminate { border-left-color: var(--part); }
.verdict { font-weight: 600; } .agrees .verdict { color: var(--ok); } .disagrees .verdict { color: var(--bad); }
.partly .verdict, .indeterminate .verdict { color: var(--part); }
details { margin: 10px 0; } summary { cursor: pointer; font-weight: 600; }
@media (max-width: 600px) { body { font-size: 15px; padding: 0 10px 32px; } h1 { font-size: 1.3rem; } }
"""  # noqa: E501
# fmt: on

_SCRIPT = """
(function () {
  function mark() {
    var imgs = document.querySelectorAll('img'); var ok = 0;
    for (var i = 0; i < imgs.length; i++) {
      var good = imgs[i].complete && imgs[i].naturalWidth > 0;
      imgs[i].setAttribute('data-loaded', good ? '1' : '0'); if (good) ok++;
    }
    document.body.setAttribute('data-images-ok', String(ok));
    document.body.setAttribute('data-images-total', String(imgs.length));
  }
  if (document.readyState === 'complete') mark(); else window.addEventListener('load', mark);
})();
"""

_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


def _e(s: object) -> str:
    return html.escape(str(s), quote=True)


def png_figure(png: bytes, alt: str, caption: str = "") -> str:
    """A ``<figure>`` with the PNG embedded as a data URI."""
    data = base64.b64encode(png).decode("ascii")
    cap = f"<figcaption>{_e(caption)}</figcaption>" if caption else ""
    src = f"data:image/png;base64,{data}"
    return f'<figure><img alt="{_e(alt)}" loading="eager" src="{src}">{cap}</figure>'


def _img(path: Path, alt: str, caption: str = "") -> str:
    if not path.exists():
        return f'<p class="muted">[figure {_e(path.name)} missing]</p>'
    return png_figure(path.read_bytes(), alt, caption)


def document(title: str, body: Sequence[str]) -> str:
    """A self-contained page (module docstring): its head, ``body``'s HTML, the script."""
    head = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        f"<title>{_e(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    return "\n".join([*head, *body, f"<script>{_SCRIPT}</script>", "</body></html>"]) + "\n"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A scrolling table of escaped cells."""
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
    tbl = f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    return f'<div class="scroll">{tbl}</div>'


def _why(parts: Sequence[tuple[str, Claim | None]]) -> str:
    """A claim's explanation: each part written where it first appears, linked after."""
    if not parts:
        return ""
    shown = []
    for text, first in parts:
        if first is None:
            shown.append(_e(text))
        else:
            shown.append(
                f'<span class="muted">As explained under <a href="#claim-{_e(first.id)}">'
                f"{_e(first.claim)}</a>.</span>"
            )
    return "<p><b>Why:</b> " + "</p><p>".join(shown) + "</p>"


def _claims(claims: Sequence[Claim], extra: Mapping[str, Sequence[tuple[str, str]]]) -> str:
    out = []
    why = written_once(claims)
    for c in claims:
        cls = c.verdict.replace(" ", "-")
        vals = "".join(f"<li>{_e(k)}: {_e(v)}</li>" for k, v in c.values)
        beyond = ""
        if c.id in extra:
            more = "".join(f"<li>{_e(k)}: {_e(v)}</li>" for k, v in extra[c.id])
            beyond = f'<p class="muted beyond">{_e(NOT_IN_VERDICT)}:</p><ul>{more}</ul>'
        expl = _why(why[c.id])
        out.append(
            f'<div class="claim {cls}" id="claim-{_e(c.id)}"><p><span class="verdict">'
            f"{_e(VERDICT_MARK[c.verdict])}</span> — {_e(c.claim)}</p>"
            f'<p class="muted">Measured as: {_e(c.measure)}.</p><ul>{vals}</ul>{beyond}{expl}</div>'
        )
    return "\n".join(out)


def render_html(summary: ReproduceSummary, out: str | Path) -> str:
    """The report as one HTML string; figures are read from the tree under ``out``."""
    out = Path(out)
    runs = summary.runs
    plant = summary.plant
    counts: dict[str, int] = {}
    for c in summary.claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    tally = ", ".join(f"{n} {v}" for v, n in counts.items())
    rf = summary.rig
    seen: dict[str, RunRecord] = {}
    for r in runs:
        seen.setdefault(r.name, r)
    toc = [("claims", "The paper's claims"), ("metrics", "Metrics")]
    toc += [("interaction", "Interaction")] if summary.interaction else []
    toc += [("invariance", "Transient invariance")] if summary.transient_invariance else []
    toc += [("friction", "Friction study")] if summary.friction_study else []
    toc += [("figures", "Scenarios"), ("design", "Controllers and decoupling")]
    scen_links = " · ".join(f'<a href="#sc-{_e(n)}">{_e(n)}</a>' for n in seen)
    nav = "".join(f'<li><a href="#{a}">{_e(t)}</a></li>' for a, t in toc)
    parts = [
        "<h1>Simultaneous position and force tracking: reproduction of Figs. 7–10</h1>",
        f'<p class="muted">pneutrack {_e(__version__)}. Plant <b>{_e(plant)}</b>; friction '
        f"F_c {rf.F_c:g} N, F_s {rf.F_s:g} N, B {rf.B:g} N·s/m; valve commands within "
        f"±{rf.u_max:g} V; A/D counts {1e3 * rf.lsb_x:.3g} mm and {rf.lsb_F:.3g} N "
        "(each run's rig.toml and manifest.json hold the rest). Errors e = reference − true "
        "output, in mm and N. Steady statistics over each scenario's steady-state windows "
        "(shaded in the figures); settling within a 2 % band of the step height. Claims: "
        f"{_e(tally)}.</p>",
        f'<nav id="toc"><ul>{nav}</ul><p class="muted">Scenarios: {scen_links}</p></nav>',
        *(
            [f'<p class="beyond">{_e(beyond_note(markdown=False))}</p>']
            if any(r.controller == BEYOND for r in runs)
            else []
        ),
        '<h2 id="claims">The paper\'s claims against the simulation</h2>',
        '<p class="muted">Each verdict is computed from the metrics below with the thresholds '
        "documented in <code>pneutrack.report.claims</code>; where the simulation disagrees, "
        "the explanation is assembled from further measurements.</p>",
        _claims(summary.claims, beyond_lines(summary)),
        '<h2 id="metrics">Metrics per scenario and controller</h2>',
        table(HEADER, metrics_rows(summary)),
    ]
    if summary.interaction:
        parts += [
            '<h2 id="interaction">Interaction</h2>',
            '<p class="muted">The paper\'s steps change both references at once; the '
            f"interaction is measured on {_e(interaction_base(runs))}'s force step alone and its "
            "position step alone: "
            "the largest error of the channel whose reference is held.</p>",
            table(INTERACTION_HEADER, interaction_rows(summary)),
        ]
    if summary.transient_invariance:
        parts += [
            '<h2 id="invariance">Transient invariance</h2>',
            table(INVARIANCE_HEADER, invariance_rows(summary)),
        ]
    if summary.friction_study:
        parts += [
            '<h2 id="friction">Friction study</h2>',
            f"<p>{_e(FRICTION_NOTE)}</p>",
            _img(out / "figures" / "friction.png", "steady errors against friction",
                 "fig8a with the paper's proposed controller; true errors solid, measured "
                 "dotted; the paper's 0.2 mm and 2.3 N dashed."),
            table(FRICTION_HEADER, friction_rows(summary.friction_study)),
        ]  # fmt: skip
    parts.append('<h2 id="figures">Scenarios</h2>')
    for name, first in seen.items():
        fig = first.scenario.paper.figures_text or first.group
        parts.append(f'<h3 id="sc-{_e(name)}">{_e(name)} <span class="muted">{_e(fig)}</span></h3>')
        parts.append(
            _img(out / name / "overlay.png", f"{name}: every controller",
                 "References solid, responses dashed; bottom row: errors in the steady-state "
                 "windows.")
        )  # fmt: skip
        # Each run's own figure (with its valve commands and pressures) stays a file of the
        # tree, linked: embedded, the 42 of a reproduction tripled the page's size.
        per = [r for r in runs if r.name == name]
        links = " · ".join(
            f'<a href="{_e(name)}/{_e(r.controller)}/figure.png">{_e(row_label(r.controller))}</a>'
            for r in per
            if (out / name / r.controller / "figure.png").exists()
        )
        if links:
            parts.append(
                '<p class="muted">Each run alone, with its valve commands against the limits '
                f"and its chamber pressures (a figure in the run's directory): {links}</p>"
            )
    parts += [
        '<h2 id="design">Controllers and decoupling with the linear model</h2>',
        _img(out / "figures" / "decoupling.png", "closed loops with H(s)",
             "|Y/R| of each controller closed with H(s) of Eq. (11); off-diagonal: interaction."),
        _img(out / "figures" / "controllers.png", "controller frequency responses",
             "Feedback part of each controller, |u / y|."),
        _img(out / "figures" / "robustness.png", "loops broken at the plant input",
             "Each channel's loop gain (Bode) and the singular values of S and T at the plant "
             "input, with H(s) (solid) and the virtual rig's linearization (dotted); margins "
             "from pneutrack design (docs/robustness.md)."),
        '<p class="muted">Generated by <code>pneutrack reproduce</code>; rebuild with '
        "<code>pneutrack report DIR</code>.</p>",
    ]  # fmt: skip
    return document("pneutrack: reproduction of Figs. 7–10", parts)


def write_html(path: str | Path, summary: ReproduceSummary, out: str | Path) -> Path:
    """Write :func:`render_html` atomically."""
    return atomic_write_text(path, render_html(summary, out))
