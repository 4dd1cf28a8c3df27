"""Arguments and conversions shared by several subcommands."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from pneutrack._types import CONTROLLERS, METHODS, PLANTS

if TYPE_CHECKING:
    from pathlib import Path

    from pneutrack._types import JsonDict
    from pneutrack.discrete import StateSpaceController
    from pneutrack.params import RigParams
    from pneutrack.scenarios import Scenario


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 0")
    return v


def port_number(text: str) -> int:
    """argparse type: a UDP port, an integer in [0, 65535] (0: let the system pick)."""
    v = non_negative_int(text)
    if v > 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed 0..65535")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    v = non_negative_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 1")
    return v


def add_rig(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", metavar="FILE", default=None, help="TOML rig file (default: Table 1)")


def add_plant(p: argparse.ArgumentParser, default: str = "rig") -> None:
    p.add_argument(
        "--plant",
        choices=PLANTS,
        default=default,
        help=f"'paper': Eqs. (1)-(10); 'rig': the virtual rig (default {default})",
    )


def add_controller(p: argparse.ArgumentParser, default: str | None = "p") -> None:
    p.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default=default,
        help=f"controller (default {default})",
    )
    p.add_argument(
        "--anti-windup",
        action="store_true",
        help="observer-form anti-windup on the feedback states (beyond the paper; off in "
        "the faithful reproduction)",
    )
    p.add_argument(
        "--shape-refs",
        action="store_true",
        help="shape the references inside the controller: steps become S-curves, slow "
        "references pass unchanged; rates derived from the rig (beyond the paper; "
        "docs/controller-options.md)",
    )
    p.add_argument(
        "--friction-comp",
        action="store_true",
        help="fine positioning against stiction: once the position reference stands still, "
        "balanced drive pulses replace the integrator's hunting; proposed controller only, "
        "switches the anti-windup gain on (beyond the paper; docs/controller-options.md)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default="tustin",
        help="discretization (default tustin)",
    )


def add_design_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--K-PF", dest="K_PF", type=positive_float, metavar="V/N", help="override [design] K_PF"
    )
    p.add_argument(
        "--K-PX", dest="K_PX", type=positive_float, metavar="V/m", help="override [design] K_PX"
    )
    p.add_argument(
        "--omega-f",
        dest="omega_f",
        type=positive_float,
        metavar="RAD/S",
        help="override [design] omega_f",
    )


def load_scenario_args(args: argparse.Namespace, rig: RigParams) -> Scenario:
    """The scenario of ``--scenario``, cut to ``--duration`` if given, checked against ``rig``."""
    from pneutrack.scenarios import load_scenario

    scenario = load_scenario(args.scenario)
    if getattr(args, "duration", None) is not None:
        scenario = scenario.with_duration(args.duration)
    scenario.check(rig)
    return scenario


def load_rig_args(args: argparse.Namespace) -> RigParams:
    """The rig of ``--rig`` with any ``--K-PF/--K-PX/--omega-f`` overrides applied.

    Its warnings (:func:`pneutrack.params.rig_warnings`) go to stderr, one line each; run
    directories record them in their manifest.
    """
    import sys

    from pneutrack.params import load_rig, rig_warnings

    rig = load_rig(args.rig)
    over = {
        k: getattr(args, k)
        for k in ("K_PF", "K_PX", "omega_f")
        if getattr(args, k, None) is not None
    }
    rig = rig.with_overrides(design=over) if over else rig
    for w in rig_warnings(rig):
        print(f"pneutrack: warning: {w}", file=sys.stderr)
    return rig


#: Files that mark a directory as holding a run (``simulate`` and ``run`` write both).
RUN_MARKERS = ("manifest.json", "log.csv")


def non_empty_path(text: str) -> str:
    """argparse type: a non-empty path (an empty --out would write into the current one)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path: name the directory to write")
    return text


def add_out(p: argparse.ArgumentParser) -> None:
    """``--out DIR`` and ``--force`` of the commands that write one run directory."""
    p.add_argument(
        "--out", required=True, type=non_empty_path, metavar="DIR", help="run directory to write"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the run already in --out (without it such a directory is refused)",
    )


def _unfinished_line(out: Path) -> tuple[str, bool] | None:
    """(one line on the run in ``out``, whether it is in progress) when its manifest still
    says ``running``; None otherwise (no manifest, an unreadable one, a finished run)."""
    from pneutrack._process import unfinished_run
    from pneutrack.errors import ParameterError
    from pneutrack.results import count_log_rows, read_json

    try:
        man = read_json(out / "manifest.json")
    except ParameterError:
        return None
    state = unfinished_run(man) if isinstance(man, dict) else None
    if state is None:
        return None
    return state.describe(repr(str(out)), count_log_rows(out / "log.csv")), state.alive


def refuse_previous_run(args: argparse.Namespace) -> None:
    """Refuse an ``--out`` that holds a previous run (a manifest.json or log.csv) unless
    ``--force``, and a run in progress even then; reads only, writes nothing.

    A run whose manifest still says ``running`` is named for what it is: in progress (its
    process is alive on this host: refused even with ``--force``), killed or crashed, or
    not to be told (another host).

    Raises
    ------
    ParameterError
    """
    from pathlib import Path

    from pneutrack.errors import ParameterError

    out = Path(args.out)
    found = [m for m in RUN_MARKERS if (out / m).exists()]
    if not found:
        return
    unfinished = _unfinished_line(out)
    if unfinished is not None and unfinished[1]:
        raise ParameterError(
            f"{unfinished[0]}; --force does not replace a run in progress: stop it first, "
            "or give another --out"
        )
    if args.force:
        return
    if unfinished is not None:
        raise ParameterError(f"{unfinished[0]}; give --force to replace it, or another --out")
    raise ParameterError(
        f"--out {str(out)!r} holds a previous run ({', '.join(found)}): give --force to "
        "replace it, or another directory"
    )


def take_over_out(args: argparse.Namespace) -> None:
    """Make ``--out`` ready for a new run, at the moment it starts writing there.

    Checks again what :func:`refuse_previous_run` checked at the start (a run may have
    begun in the directory since), then under ``--force`` removes the files a previous
    run and its report left (:func:`pneutrack.results.clear_run_dir`: the package's own
    file names only), so that no report, figure or metrics of that run stays beside the
    new log.

    Raises
    ------
    ParameterError
    """
    from pneutrack.results import clear_run_dir

    refuse_previous_run(args)
    if args.force:
        clear_run_dir(args.out)


#: Options that choose the controller, which a controller file replaces.
_CONTROLLER_OPTIONS = (
    "--controller", "--anti-windup", "--shape-refs", "--friction-comp", "--method", "--K-PF",
    "--K-PX", "--omega-f",
)  # fmt: skip


def controller_from_file(
    args: argparse.Namespace, rig: RigParams
) -> tuple[StateSpaceController, JsonDict]:
    """The controller of ``--controller-file`` and the document to copy into the run
    directory, checked against ``rig`` (:meth:`ControllerFile.check_rig`).

    Raises
    ------
    ParameterError
        An option that chooses the controller was given too, the file is refused, or it
        was made for other Ts, operating point, u_max or converters than ``rig``'s.
    """
    from pneutrack.controller_file import read_controller_file
    from pneutrack.discrete import load_controller
    from pneutrack.errors import ParameterError

    given = [
        o for o in _CONTROLLER_OPTIONS
        if any(a == o or a.startswith(o + "=") for a in getattr(args, "argv", ()))
    ]  # fmt: skip
    if given:
        raise ParameterError(
            f"--controller-file carries the controller and its options: drop {given[0]}"
        )
    f = read_controller_file(args.controller_file)
    f.check_rig(rig)
    return load_controller(f), f.document


def controller_args(
    args: argparse.Namespace, rig: RigParams
) -> tuple[StateSpaceController, JsonDict]:
    """The controller of ``--controller-file`` (:func:`controller_from_file`), or else of
    ``--controller`` and its options built from ``rig``, with its controller file.

    Raises
    ------
    PneutrackError
        A refused file or option, or a design that fails its check.
    """
    from pneutrack.discrete import build_controller
    from pneutrack.export import controller_document

    if getattr(args, "controller_file", None) is not None:
        return controller_from_file(args, rig)
    ctrl = build_controller(
        rig, args.controller, method=args.method, anti_windup=args.anti_windup,
        shaping=args.shape_refs, friction_comp=args.friction_comp,
    )  # fmt: skip
    return ctrl, controller_document(ctrl, rig)
