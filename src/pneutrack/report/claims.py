"""The paper's Section 5 claims, judged from the reproduction's metrics.

:func:`evaluate_claims` reads the summary built by :func:`pneutrack.reproduce.summarize`
(every run's metrics, the interaction runs, the transient invariance, the linear loops)
and returns one record per claim with the values that decide it, a verdict computed from
them, and — where the simulation does not agree — an explanation assembled from further
metrics (saturation, the linear loop's overshoot, steady-state vibration, the diagnostic
runs). Nothing is hard-coded but the paper's statements and the thresholds below.

Verdicts: ``agrees``, ``partly`` (some of the compared cases agree), ``disagrees``, or
``not assessed`` (the runs needed are not in the set).

Thresholds (documented choices, not tuned to the results)
---------------------------------------------------------
PAPER_FACTOR = 3
    A reported number is matched when the simulated one lies within a factor 3 of it;
    for means, which are zero up to noise, when ``|mean| <= max(3 |paper|, 1 A/D count)``.
MUCH_SMALLER = 0.5
    "Much smaller" errors: the proposed controller's RMS error at most half the P
    controller's, on the same references.
INVARIANT_TOL = 0.05
    "The transient does not change with the reference": step responses normalized by the
    step height differ by at most 5 % of the height over the first second.
VISIBLE = 0.02
    Interaction is "shown" when one output's excursion caused by the other reference is
    at least the 2 % settling band of its own step.
VIBRATION_COUNTS = 4, VIBRATION_HZ = 10
    "Slow vibration near steady state": the de-meaned steady-state error has a
    peak-to-peak of at least 4 A/D counts at a zero-crossing frequency below 10 Hz.

References
----------
Paper, Section 5, Figs. 7-10; NOTES.md, traps 4 and 5 and "What the paper reports".
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = [
    "PAPER",
    "PAPER_FACTOR",
    "MUCH_SMALLER",
    "INVARIANT_TOL",
    "VISIBLE",
    "VIBRATION_COUNTS",
    "VIBRATION_HZ",
    "evaluate_claims",
    "pooled_stats",
]

PAPER = {"mean_e_x": -0.021e-3, "mean_e_f": 0.093, "std_e_x": 0.2e-3, "std_e_f": 2.3}
"""Fig. 8 statistics the paper reports (SI: m, N)."""

PAPER_FACTOR = 3.0
MUCH_SMALLER = 0.5
INVARIANT_TOL = 0.05
VISIBLE = 0.02
VIBRATION_COUNTS = 4
VIBRATION_HZ = 10.0

_GROUPS = (
    ("steps", "Fig. 8", ("fig8a", "fig8b")),
    ("step/sine", "Fig. 9", ("fig9a", "fig9b")),
    ("sine/sine", "Fig. 10", ("fig10a", "fig10b")),
)


def mm(v: float | None, digits: int = 3) -> str:
    """Metres as a millimetre string."""
    return "n/a" if v is None else f"{1e3 * v:.{digits}f} mm"


def newton(v: float | None, digits: int = 2) -> str:
    """Newtons as a string."""
    return "n/a" if v is None else f"{v:.{digits}f} N"


def pct(v: float | None, digits: int = 1) -> str:
    return "n/a" if v is None else f"{v:.{digits}f} %"


def pooled_stats(stats: Iterable[dict[str, Any]]) -> dict[str, float | None]:
    """Mean, std and RMS over the union of samples of several ``error_stats`` dicts."""
    n = 0
    s1 = 0.0
    s2 = 0.0
    for st in stats:
        k = int(st.get("n") or 0)
        if k == 0 or st["mean"] is None:
            continue
        n += k
        s1 += k * st["mean"]
        s2 += k * st["rms"] ** 2
    if n == 0:
        return {"mean": None, "std": None, "rms": None, "n": 0}
    mean = s1 / n
    return {
        "mean": mean,
        "std": math.sqrt(max(s2 / n - mean * mean, 0.0)),
        "rms": math.sqrt(s2 / n),
        "n": n,
    }


class _Runs:
    def __init__(self, summary: dict[str, Any]) -> None:
        self.by = {(m["scenario"], m["controller"]): m for m in summary["runs"]}
        self.s = summary

    def get(self, scenario: str, controller: str) -> dict[str, Any] | None:
        m = self.by.get((scenario, controller))
        return m if m is not None and m.get("status", "ok") == "ok" else m

    def have(self, pairs: Iterable[tuple[str, str]]) -> bool:
        return all(p in self.by for p in pairs)


def _claim(
    cid: str, figure: str, claim: str, measure: str, verdict: str,
    values: Sequence[tuple[str, str]], explanation: str = "", paper: str = "",
) -> dict[str, Any]:  # fmt: skip
    return {
        "id": cid,
        "figure": figure,
        "claim": claim,
        "measure": measure,
        "paper": paper,
        "values": [list(v) for v in values],
        "verdict": verdict,
        "explanation": explanation,
    }


def _not_assessed(cid: str, figure: str, claim: str, what: str) -> dict[str, Any]:
    return _claim(
        cid, figure, claim, what, "not assessed", [], "the runs needed are not in this set"
    )


def _saturation_text(runs: Sequence[dict[str, Any]], u_max: float) -> str:
    parts = []
    for m in runs:
        sat = m["saturation"]
        parts.append(
            f"{m['scenario']}/{m['controller']}: u_a {100 * sat['u_a']:.1f} %, "
            f"u_b {100 * sat['u_b']:.1f} % of samples"
        )
    return f"valves at the ±{u_max:g} V limit ({'; '.join(parts)})"


def _overshoots(m: dict[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for s in m["steps"]:
        out[s["channel"]] = max(out.get(s["channel"], 0.0), s["overshoot_pct"])
    return out


def _transient_explanation(R: _Runs, names: Sequence[str]) -> str:
    """Why the proposed controller's step transients are large: trap 4 and trap 5, measured."""
    s = R.s
    lin = s["linear"].get("proposed")
    runs = [m for n in names if (m := R.get(n, "proposed")) is not None]
    if lin is None or not runs:
        return ""
    obs = [_overshoots(m) for m in runs]
    obs_F = max((o.get("F", 0.0) for o in obs), default=0.0)
    obs_x = max((o.get("x", 0.0) for o in obs), default=0.0)
    hF = max(
        (abs(st["height"]) for m in runs for st in m["steps"] if st["channel"] == "F"), default=0.0
    )
    hx = max(
        (abs(st["height"]) for m in runs for st in m["steps"] if st["channel"] == "x"), default=0.0
    )
    text = (
        f"H_YR is type 3 (Eq. 30): the step error has zero integral, so the linear loop with "
        f"H(s) overshoots by {lin['overshoot_F_pct']:.0f} % (force) and "
        f"{lin['overshoot_x_pct']:.0f} % (position) by design (NOTES trap 4); observed "
        f"{obs_F:.0f} % and {obs_x:.0f} %. "
    )
    if hF or hx:
        text += (
            f"Unsaturated, these steps would ask for {lin['u_a_per_N'] * hF:.1f} V on u_a and "
            f"{lin['u_b_per_m'] * hx:.1f} V on u_b; {_saturation_text(runs, s['u_max'])}, "
            f"and the controller's integrators wind up (NOTES trap 5). "
        )
    aw = R.get("fig8a-anti-windup", "proposed")
    if aw is not None:
        o = _overshoots(aw)
        text += (
            f"Diagnostic fig8a with anti-windup (not the paper's controller): overshoot "
            f"{o.get('F', 0.0):.0f} % (force) and {o.get('x', 0.0):.0f} % (position), whole-run "
            f"RMS e_x {mm(aw['whole']['e_x']['rms'])}, e_f {newton(aw['whole']['e_f']['rms'])}."
        )
    return text


def _vibration_explanation(R: _Runs, names: Sequence[str]) -> str:
    s = R.s
    parts = []
    for n in names:
        m = R.get(n, "proposed")
        if m is None or m["vibration"]["e_x"]["p2p"] is None:
            continue
        if not m["vibration"]["e_x"].get("reference_constant", True):
            continue  # a tracking error, not a vibration about a steady state
        v = m["vibration"]["e_x"]
        parts.append(f"{n}: {mm(v['p2p'], 2)} peak-to-peak at {v['freq_hz']:.1f} Hz")
    text = ""
    if parts:
        text = (
            "The proposed controller's position error hunts in a limit cycle near steady state ("
            + "; ".join(parts)
            + f"): its integrators against the rig's Coulomb friction ({s['friction']['F_c']:g} N) "
            f"and stiction (breakaway {s['friction']['F_s']:g} N) make the pistons stick and slip. "
        )
    vis = R.get("fig8a-viscous-friction", "proposed")
    if vis is not None and vis["steady"]["e_x"]["std"] is not None:
        text += (
            f"Diagnostic fig8a with viscous friction only: steady std e_x "
            f"{mm(vis['steady']['e_x']['std'])}, e_f {newton(vis['steady']['e_f']['std'])}, "
            f"vibration {mm(vis['vibration']['e_x']['p2p'], 3)} peak-to-peak."
        )
    return text


def _match(sim: float | None, paper: float, floor: float, is_mean: bool) -> bool:
    if sim is None:
        return False
    if is_mean:
        return abs(sim) <= max(PAPER_FACTOR * abs(paper), floor)
    return paper / PAPER_FACTOR <= abs(sim) <= paper * PAPER_FACTOR


def _fig8_numbers(R: _Runs) -> list[dict[str, Any]]:
    s = R.s
    names = ("fig8a", "fig8b")
    claim_base = "Fig. 8 (proposed controller, steps): "
    if not R.have((n, "proposed") for n in names):
        return [
            _not_assessed("fig8-stats", "Fig. 8", claim_base + "error statistics", "fig8a, fig8b")
        ]
    runs = [R.by[(n, "proposed")] for n in names]
    out = []
    for key, unit_fmt, lsb, label in (
        ("e_x", mm, s["lsb"]["x"], "e_x"),
        ("e_f", newton, s["lsb"]["F"], "e_f"),
    ):
        st = pooled_stats(m["steady"][key] for m in runs)
        wh = pooled_stats(m["whole"][key] for m in runs)
        for stat in ("mean", "std"):
            paper = PAPER[f"{stat}_{key}"]
            ok = _match(st[stat], paper, lsb, stat == "mean")
            expl = ""
            if not ok:
                expl = _vibration_explanation(R, names) if key == "e_x" or stat == "std" else ""
                if not expl:
                    expl = _transient_explanation(R, names)
            out.append(
                _claim(
                    f"fig8-{stat}-{key}",
                    "Fig. 8",
                    f"{claim_base}{stat} of {label} is {unit_fmt(paper, 3)}",
                    "pooled over the steady-state windows of fig8a and fig8b (the paper does not "
                    "say over which samples; over whole runs the step transients dominate); "
                    f"matched within a factor {PAPER_FACTOR:g}"
                    + (
                        f" or below {PAPER_FACTOR:g}x|paper| / one A/D count"
                        if stat == "mean"
                        else ""
                    ),
                    "agrees" if ok else "disagrees",
                    [
                        ("paper", unit_fmt(paper, 3)),
                        ("simulated, steady windows", unit_fmt(st[stat], 3)),
                        ("simulated, whole runs", unit_fmt(wh[stat], 3)),
                    ],
                    expl,
                    paper=unit_fmt(paper, 3),
                )
            )
    return out


def _p_interaction(R: _Runs) -> list[dict[str, Any]]:
    inter = R.s["interaction"]
    out = []
    claim = "Fig. 7: the P controller shows interaction between force and position"
    if "p" not in inter:
        out.append(_not_assessed("p-interaction", "Fig. 7", claim, "interaction runs"))
    else:
        i = inter["p"]
        xf, fx = i["x_from_F"], i["F_from_x"]
        ok = xf["relative"] >= VISIBLE and fx["relative"] >= VISIBLE
        part = xf["relative"] >= VISIBLE or fx["relative"] >= VISIBLE
        out.append(
            _claim(
                "p-interaction",
                "Fig. 7",
                claim,
                "single-channel step runs (fig7a's force step alone, its position step alone): "
                "the held channel's largest |e|, relative to that channel's own step; shown when "
                f">= {100 * VISIBLE:g} % (the settling band)",
                "agrees" if ok else ("partly" if part else "disagrees"),
                [
                    (
                        "x excursion from the F step",
                        f"{mm(xf['max_abs'], 2)} ({pct(100 * xf['relative'])} of the x step)",
                    ),
                    (
                        "F excursion from the x step",
                        f"{newton(fx['max_abs'], 1)} ({pct(100 * fx['relative'])} of the F step)",
                    ),
                ],
            )
        )
    claim = "Eq. (19): the proposed controller removes the interaction"
    if "proposed" not in inter or "p" not in inter:
        out.append(_not_assessed("proposed-interaction", "Figs. 7-8", claim, "interaction runs"))
    else:
        q, p = inter["proposed"], inter["p"]
        rows = []
        ok_all = True
        for k, lab, fmt in (
            ("x_from_F", "x from the F step", mm),
            ("F_from_x", "F from the x step", newton),
        ):
            smaller = q[k]["relative"] < p[k]["relative"]
            ok_all &= smaller and q[k]["relative"] < VISIBLE
            rows.append(
                (lab, f"proposed {fmt(q[k]['max_abs'])} ({pct(100 * q[k]['relative'])}) vs P "
                      f"{fmt(p[k]['max_abs'])} ({pct(100 * p[k]['relative'])})")
            )  # fmt: skip
        expl = ""
        if not ok_all:
            lin = R.s["linear"].get("proposed", {})
            expl = (
                f"With the linear model the cross terms are zero to round-off "
                f"({lin.get('x_per_F', float('nan')):.1e} m/N, "
                f"{lin.get('F_per_x', float('nan')):.1e} N/m); "
                "what remains on the rig comes from what the model leaves out (orifice flow, "
                "friction with stiction, valve dynamics) and from saturation, where the "
                "non-interaction controller's cancellation no longer holds. "
                + _vibration_explanation(R, ("fig8a", "fig8b"))
            )
        out.append(
            _claim(
                "proposed-interaction",
                "Figs. 7-8",
                claim,
                "same single-channel runs as for P; agrees when the proposed controller's "
                f"excursions are smaller than P's and below {100 * VISIBLE:g} % of the own step",
                "agrees" if ok_all else "disagrees",
                rows,
                expl,
            )
        )
    return out


def _p_vibration(R: _Runs) -> dict[str, Any]:
    claim = "Fig. 7: with the P controller slow vibrations appear near the steady state"
    names = [n for n in ("fig7a", "fig7b") if (n, "p") in R.by]
    if not names:
        return _not_assessed("p-vibration", "Fig. 7", claim, "fig7a, fig7b with P")
    s = R.s
    lim_x = VIBRATION_COUNTS * s["lsb"]["x"]
    rows = []
    hits = 0
    for n in names:
        v = R.by[(n, "p")]["vibration"]["e_x"]
        if v["p2p"] is None:
            continue
        hit = v["p2p"] >= lim_x and 0 < v["freq_hz"] < VIBRATION_HZ
        hits += hit
        rows.append(
            (f"{n} e_x, steady window", f"{mm(v['p2p'], 2)} peak-to-peak at {v['freq_hz']:.1f} Hz")
        )
    verdict = "agrees" if hits == len(rows) and rows else ("partly" if hits else "disagrees")
    expl = ""
    if verdict != "agrees":
        expl = "On a plant without stiction (e.g. --plant paper) a P loop settles without hunting."
    return _claim(
        "p-vibration",
        "Fig. 7",
        claim,
        f"de-meaned e_x in the steady window: peak-to-peak >= {VIBRATION_COUNTS} A/D counts "
        f"({mm(lim_x, 2)}) at a zero-crossing frequency below {VIBRATION_HZ:g} Hz",
        verdict,
        rows,
        expl,
    )


def _p_large_errors(R: _Runs) -> dict[str, Any]:
    claim = "Fig. 7: the P controller leaves large errors in the transient and the steady state"
    names = [
        n
        for n in ("fig7a", "fig7b")
        if (n, "p") in R.by and (n.replace("7", "8"), "proposed") in R.by
    ]
    if not names:
        return _not_assessed(
            "p-large-errors", "Fig. 7", claim, "fig7a/b with P and fig8a/b with proposed"
        )
    rows = []
    ok_steady = True
    ok_whole = True
    for n in names:
        p = R.by[(n, "p")]
        q = R.by[(n.replace("7", "8"), "proposed")]
        for key, fmt in (("e_x", mm), ("e_f", newton)):
            ps, qs = p["steady"][key], q["steady"][key]
            pw, qw = p["whole"][key], q["whole"][key]
            if ps["rms"] is not None and qs["rms"] is not None:
                ok_steady &= ps["rms"] > qs["rms"]
                rows.append(
                    (
                        f"{n} {key} steady mean / RMS",
                        f"P {fmt(ps['mean'])} / {fmt(ps['rms'])} vs proposed "
                        f"{fmt(qs['mean'])} / {fmt(qs['rms'])}",
                    )
                )  # fmt: skip
            ok_whole &= pw["rms"] > qw["rms"]
            rows.append(
                (f"{n} {key} whole-run RMS", f"P {fmt(pw['rms'])} vs proposed {fmt(qw['rms'])}")
            )
    verdict = (
        "agrees" if ok_steady and ok_whole else ("partly" if ok_steady or ok_whole else "disagrees")
    )
    expl = ""
    if verdict != "agrees":
        expl = ""
        if not ok_whole:
            expl += _transient_explanation(R, ("fig8a", "fig8b")) + " "
        if not ok_steady:
            expl += _vibration_explanation(R, ("fig8a", "fig8b"))
    return _claim(
        "p-large-errors",
        "Fig. 7",
        claim,
        "P (fig7a/b) against the proposed controller on the same references (fig8a/b): "
        "steady-window and whole-run RMS errors larger for P",
        verdict,
        rows,
        expl.strip(),
    )


def _invariance(R: _Runs) -> list[dict[str, Any]]:
    inv = R.s["transient_invariance"]
    out = []
    for cid, ctrl, fig, claim, want_invariant in (
        ("p-transient-changes", "p", "Fig. 7",
         "Fig. 7: the P controller's transient changes with the reference", False),
        ("proposed-transient-invariant", "proposed", "Fig. 8",
         "Fig. 8: the proposed controller's transient does not change with the reference", True),
    ):  # fmt: skip
        if ctrl not in inv or inv[ctrl]["F"] is None and inv[ctrl]["x"] is None:
            out.append(_not_assessed(cid, fig, claim, "both step scenarios"))
            continue
        d = inv[ctrl]
        spreads = [v for v in (d["F"], d["x"]) if v is not None]
        invariant = all(v <= INVARIANT_TOL for v in spreads)
        ok = invariant if want_invariant else not invariant
        rows = [
            (
                "force, largest difference",
                pct(None if d["F"] is None else 100 * d["F"]) + " of the step",
            ),
            (
                "position, largest difference",
                pct(None if d["x"] is None else 100 * d["x"]) + " of the step",
            ),
        ]
        expl = ""
        if not ok and want_invariant:
            runs = [m for n in d["scenarios"] if (m := R.get(n, ctrl)) is not None]
            lin = R.s["linear"][ctrl]
            expl = (
                "Shape invariance holds for a linear loop. Here "
                f"{_saturation_text(runs, R.s['u_max'])}: the ±500 N / ±0.05 m steps ask for "
                f"{lin['u_a_per_N'] * 500:.0f} V and {lin['u_b_per_m'] * 0.05:.0f} V unsaturated "
                "(NOTES trap 5), so the response depends on the step's size and direction "
                "(A1 != A2, supply and exhaust flows differ), and friction adds a "
                "direction-dependent force. See the small-step test in tests/test_claims.py: "
                "on the paper plant, unsaturated, the normalized responses agree."
            )
        out.append(
            _claim(
                cid,
                fig,
                claim,
                "step responses normalized by their height, (y - y(t_s)) / h, over "
                f"{d['horizon']:g} s, compared across {', '.join(d['scenarios'])}; unchanged "
                "when they differ by at most "
                f"{100 * INVARIANT_TOL:g} % of the step",
                "agrees" if ok else "disagrees",
                rows,
                expl,
            )
        )
    return out


def _smaller_errors(R: _Runs) -> list[dict[str, Any]]:
    out = []
    for label, fig, names in _GROUPS:
        claim = f"{fig}: the proposed controller's errors are much smaller than P's ({label})"
        pairs = [n for n in names if (n, "p") in R.by and (n, "proposed") in R.by]
        if not pairs:
            out.append(_not_assessed(f"smaller-{label}", fig, claim, ", ".join(names)))
            continue
        rows = []
        n_ok = 0
        n_all = 0
        for n in pairs:
            p, q = R.by[(n, "p")], R.by[(n, "proposed")]
            for key, fmt in (("e_x", mm), ("e_f", newton)):
                pr, qr = p["whole"][key]["rms"], q["whole"][key]["rms"]
                ratio = qr / pr if pr else math.inf
                good = ratio <= MUCH_SMALLER
                n_ok += good
                n_all += 1
                rows.append(
                    (
                        f"{n} {key} whole-run RMS",
                        f"proposed {fmt(qr)} vs P {fmt(pr)} (ratio {ratio:.2f})",
                    )
                )
        verdict = "agrees" if n_ok == n_all else ("partly" if n_ok else "disagrees")
        expl = ""
        if verdict != "agrees":
            expl = _transient_explanation(
                R, [n for n in pairs if any(True for _ in R.by[(n, "proposed")]["steps"])]
            )
            vib = _vibration_explanation(R, pairs)
            if vib:
                expl += " " + vib
        out.append(
            _claim(
                f"smaller-{label.replace('/', '-')}",
                fig,
                claim,
                f"whole-run RMS of e_x and e_f, proposed / P <= {MUCH_SMALLER:g} on each "
                "scenario and channel",
                verdict,
                rows,
                expl.strip(),
            )
        )
    return out


def evaluate_claims(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Judge every claim of Section 5 from ``summary`` (see the module docstring).

    Returns
    -------
    list of dict
        ``{"id", "figure", "claim", "measure", "paper", "values": [[label, text], ...],
        "verdict", "explanation"}``.
    """
    R = _Runs(summary)
    claims: list[dict[str, Any]] = []
    claims += _fig8_numbers(R)
    claims += _p_interaction(R)
    claims.append(_p_vibration(R))
    claims.append(_p_large_errors(R))
    claims += _invariance(R)
    claims += _smaller_errors(R)
    return claims
