"""Measure the exported C code against the Python controller over every builtin scenario.

    python docs/scripts/c_export_error.py [--cc cc]

For each controller variant, writes the C code of ``pneutrack export --format c`` in
double and in float (``--float``) into a temporary directory, compiles ``main.c`` with
``cc -std=c99 -O2``, simulates every builtin scenario on Table 1's virtual rig (seed 0)
with the Python controller, replays its F_meas, x_meas, F_ref, x_ref through the C code and
prints, as the markdown table of docs/controller-file.md, the largest difference |u_C -
(centre + u_Python)| [V] over all samples of all scenarios, and the scenario where it
occurs. Friction compensation is exported in double only.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from pneutrack.ccode import VECTOR_COLUMNS, c_sources
from pneutrack.controller_file import parse_controller_file
from pneutrack.discrete import build_controller
from pneutrack.export import controller_document
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.results import log_csv_text
from pneutrack.scenarios import BUILTIN, load_scenario
from pneutrack.sim import simulate

VARIANTS = (
    ("p", False, False, False),
    ("p", True, False, False),
    ("noninteracting", False, False, False),
    ("noninteracting", True, False, False),
    ("proposed", False, False, False),
    ("proposed", True, False, False),
    ("proposed", True, True, False),
    ("proposed", True, True, True),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cc", default="cc", help="C compiler (default cc)")
    args = ap.parse_args()
    rig = RigParams()
    plant = make_plant(rig, "rig")
    print("| controller | options | double [V] | float (`--float`) [V] |")
    print("| --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for name, aw, sh, fc in VARIANTS:
            ctrl = build_controller(rig, name, anti_windup=aw, shaping=sh, friction_comp=fc)
            f = parse_controller_file(controller_document(ctrl, rig))
            cells = []
            for single in (False, True):
                if single and fc:
                    cells.append("(not exported)")
                    continue
                d = Path(tmp) / f"{name}-{aw}-{sh}-{fc}-{single}"
                d.mkdir()
                for file, text in c_sources(f, single=single).items():
                    (d / file).write_text(text, encoding="utf-8")
                exe = d / "replay"
                subprocess.run(
                    [args.cc, "-std=c99", "-O2", "-o", str(exe), str(d / "main.c"),
                     str(d / "pneutrack_controller.c"), "-lm"],
                    check=True,
                )  # fmt: skip
                worst = (0.0, "")
                for sc in BUILTIN:
                    res = simulate(plant, ctrl, load_scenario(sc, rig).references(rig))
                    data = np.column_stack([res[c] for c in VECTOR_COLUMNS])
                    csv = d / "vectors.csv"
                    csv.write_text(log_csv_text(data, VECTOR_COLUMNS), encoding="utf-8")
                    out = subprocess.run(
                        [str(exe), str(csv)], capture_output=True, text=True, check=True
                    )
                    got = np.loadtxt(out.stdout.splitlines(), delimiter=",", ndmin=2)
                    err = float(np.max(np.abs(got - (f.calibration.centre + data[:, 4:6]))))
                    worst = max(worst, (err, sc))
                cells.append(f"{worst[0]:.2g} ({worst[1]})" if worst[0] > 0 else "0")
            opts = " ".join(
                o for o, on in (("--anti-windup", aw), ("--shape-refs", sh),
                                ("--friction-comp", fc)) if on
            )  # fmt: skip
            print(f"| {name} | {opts or '(none)'} | {cells[0]} | {cells[1]} |", flush=True)


if __name__ == "__main__":
    main()
