"""What ``pneutrack identify`` writes: the identified rig file, ``fit.json`` and the table.

The rig file is the base file with the identified values, each commented with its
standard error; a parameter the data do not determine (relative standard error above
50 %) keeps the base file's value, and its comment and the console say which experiment
would determine it.
"""

from __future__ import annotations

import math
import re

import numpy as np

from pneutrack.identify.fit import NOT_DETERMINED, FitResult
from pneutrack.params import RigParams, rig_to_toml

__all__ = ["KEYS", "WHICH_EXPERIMENT", "identified_rig", "rig_toml_text", "fit_json", "table"]

#: Rig-file section and key of each fitted parameter (the valve offsets have none).
KEYS: dict[str, tuple[str, str]] = {
    "k_qa": ("paper", "k_qa"),
    "k_qb": ("paper", "k_qb"),
    "k_p0": ("paper", "k_p0"),
    "B": ("paper", "B"),
    "F_c": ("paper", "F_c"),
    "F_s": ("friction", "F_s"),
    "v_s": ("friction", "v_s"),
    "V0": ("paper", "V0"),
    "kappa": ("paper", "kappa"),
}

#: The shipped experiment that determines each parameter
#: (docs/identification-experiments.md).
WHICH_EXPERIMENT: dict[str, str] = {
    "k_qa": "ident-prbs or ident-chirp",
    "k_qb": "ident-prbs or ident-chirp",
    "k_p0": "ident-hold",
    "B": "ident-ramps (several speeds)",
    "F_c": "ident-ramps",
    "F_s": "ident-ramps (starts from rest)",
    "v_s": "ident-ramps (slow speeds, near v_s)",
    "u_off_a": "ident-hold",
    "u_off_b": "ident-hold",
    "c_p": "ident-prbs with ident-hold",
    "V0": "ident-ramps with the chamber pressures logged (long strokes)",
    "kappa": "ident-chirp with the chamber pressures logged",
}


def identified_rig(base: RigParams, r: FitResult) -> RigParams:
    """The base file with every identified parameter replaced by its estimate."""
    over: dict[str, dict[str, float]] = {}
    for i, name in enumerate(r.names):
        if name in KEYS and r.identified[i]:
            sec, key = KEYS[name]
            over.setdefault(sec, {})[key] = float(r.estimate[i])
    return base.with_overrides(**over) if over else base


def _rel(r: FitResult, i: int) -> float:
    v = abs(float(r.estimate[i]))
    return float(r.stderr[i]) / v if v > 0 else math.inf


def rig_toml_text(base: RigParams, r: FitResult, sources: list[str]) -> str:
    """The identified rig file, its fitted keys commented (module docstring)."""
    text = rig_to_toml(identified_rig(base, r))
    lines = text.splitlines()
    section = ""
    for n, line in enumerate(lines):
        m = re.match(r"\[(\w+)\]", line)
        if m:
            section = m.group(1)
            continue
        key = line.split("=", 1)[0].strip()
        for i, name in enumerate(r.names):
            if KEYS.get(name) != (section, key):
                continue
            value = line.split("#", 1)[0].rstrip()
            if r.identified[i]:
                note = f"identified: +- {r.stderr[i]:.3g} ({100 * _rel(r, i):.2g} %)"
            else:
                note = (
                    f"NOT identified (standard error {100 * _rel(r, i):.3g} % > "
                    f"{100 * NOT_DETERMINED:.0f} %): base value kept; {WHICH_EXPERIMENT[name]} "
                    "would determine it"
                )
            lines[n] = f"{value}  # {note}"
    head = [
        "# Identified by pneutrack identify from: " + ", ".join(sources),
        f"# Fit model: {r.model!r} (docs/identify.md).",
        "# Each fitted value is commented with its standard error (fit.json has the",
        "# correlations); the other values are the base file's.",
        "",
    ]
    return "\n".join(head + lines) + "\n"


def fit_json(r: FitResult, sources: list[str]) -> dict[str, object]:
    """``fit.json``: per parameter estimate, standard error, base value, identified; the
    correlation matrix; the residual RMS per experiment and channel."""
    corr = np.where(np.isfinite(r.correlation), r.correlation, np.nan)
    return {
        "sources": sources,
        "model": r.model,
        "parameters": {
            name: {
                "estimate": float(r.estimate[i]),
                "stderr": float(r.stderr[i]),
                "relative_stderr": _rel(r, i) if name in KEYS else None,
                "base": float(r.base[i]),
                "identified": bool(r.identified[i]),
                "rig_file_key": ".".join(KEYS[name]) if name in KEYS else None,
                "determined_by": WHICH_EXPERIMENT[name],
            }
            for i, name in enumerate(r.names)
        },
        "correlation": {"names": list(r.names), "matrix": corr.tolist()},
        "residual_rms": {
            k: {"x_m": v["x"], "F_N": v["F"], **({"P_Pa": v["P"]} if "P" in v else {})}
            for k, v in r.rms.items()
        },
        "evaluations": r.nfev,
        "seconds": r.seconds,
        "optimizer": r.message,
    }


def table(r: FitResult) -> str:
    """The console table: parameter, base, estimate, standard error, identified."""
    rows = [f"{'parameter':10s} {'base':>11s} {'estimate':>11s} {'std error':>10s}  identified"]
    for i, name in enumerate(r.names):
        mark = "yes" if r.identified[i] else f"NO: run {WHICH_EXPERIMENT[name]}"
        rows.append(
            f"{name:10s} {r.base[i]:11.4g} {r.estimate[i]:11.4g} {r.stderr[i]:10.2g}  {mark}"
        )
    for k, v in r.rms.items():
        P = f", P {1e-3 * v['P']:.2f} kPa" if "P" in v else ""
        rows.append(f"residual RMS {k}: x {1e3 * v['x']:.3f} mm, F {v['F']:.2f} N{P}")
    return "\n".join(rows)
