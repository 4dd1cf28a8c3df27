"""``pneutrack tune``: a local page with sliders for the design and the rig (docs/tune.md)."""

from __future__ import annotations

import argparse

from pneutrack.commands._common import add_rig, port_number

NAME = "tune"
HELP = (
    "tune in the browser: a local Bokeh page (127.0.0.1 only) with sliders for the design "
    "gains and the rig values, live responses, loop gains, poles and margins; saves a rig file"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_rig(p)
    p.add_argument("--scenario", default="fig8a", metavar="NAME",
                   help="the scenario the page opens with (default fig8a)")  # fmt: skip
    p.add_argument("--port", type=port_number, default=5006, metavar="N",
                   help="port on 127.0.0.1 (default 5006)")  # fmt: skip
    p.add_argument("--no-browser", action="store_true", help="do not open the system browser")


def run(args: argparse.Namespace) -> int:
    import functools
    import socket
    import sys
    from pathlib import Path

    from pneutrack.commands._common import load_rig_args
    from pneutrack.errors import ParameterError
    from pneutrack.scenarios import load_scenario

    rig = load_rig_args(args)
    load_scenario(args.scenario, rig)  # refused here, in one line, before the server starts
    with socket.socket() as s:  # a port in use is one line, not a traceback from the server
        try:
            s.bind(("127.0.0.1", args.port))
        except OSError as exc:
            raise ParameterError(
                f"--port {args.port}: cannot listen on 127.0.0.1 ({exc})"
            ) from None

    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.server.server import Server

    from pneutrack.tune.app import make_document

    build = functools.partial(make_document, rig=rig, scenario=args.scenario, save_dir=Path.cwd())
    app = Application(FunctionHandler(build))
    origins = [f"127.0.0.1:{args.port}", f"localhost:{args.port}"]
    server = Server({"/": app}, port=args.port, address="127.0.0.1",
                    allow_websocket_origin=origins, num_procs=1)  # fmt: skip
    server.start()
    url = f"http://127.0.0.1:{args.port}/"
    print(f"pneutrack tune: {url} (Ctrl-C stops)", file=sys.stderr, flush=True)
    if not args.no_browser:
        server.io_loop.add_callback(server.show, "/")
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        server.io_loop.close(all_fds=False)
    print("pneutrack tune: stopped", file=sys.stderr)
    return 0
