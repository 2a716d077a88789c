"""``arena view``: the viser match viewer, a spectator of a running match server."""

from __future__ import annotations

import argparse
import signal
import threading
from urllib.parse import urlsplit

from arena_cli.errors import UsageError


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535: {text!r}")
    return v


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("view", help="3D match viewer (viser): follow a match live or replay trials")
    p.add_argument(
        "--url",
        default="http://127.0.0.1:8000",
        help="the match server (default: http://127.0.0.1:8000)",
    )
    p.add_argument("--port", type=_port, default=8080, help="viewer port (default: 8080)")
    p.add_argument("--host", default="127.0.0.1", help="viewer address (default: 127.0.0.1)")
    p.add_argument(
        "--match",
        metavar="ID",
        help="match to follow (default: the exhibition, else the newest running match)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    parts = urlsplit(args.url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise UsageError(f"--url must be http://host:port, got {args.url!r}")
    from web.viewer import Viewer  # viser starts threads; import it only when used

    viewer = Viewer(args.url, host=args.host, port=args.port, match_id=args.match).start()
    if args.port and viewer.port != args.port:
        print(f"arena view: port {args.port} is in use; the viewer is on {viewer.port}", flush=True)
    print(f"arena view: http://{args.host}:{viewer.port}  (following {args.url})", flush=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0
