"""``troupe serve``: the local web app (see :mod:`troupe.serve.app`)."""

from __future__ import annotations

import argparse

from troupe.cli.main import positive_float, positive_int


def cmd_serve(args: argparse.Namespace) -> None:
    import ipaddress
    import socket

    import uvicorn

    from troupe.errors import TroupeError
    from troupe.serve.app import ServeSettings, create_app

    try:
        loopback = ipaddress.ip_address(socket.gethostbyname(args.host)).is_loopback
    except (OSError, ValueError):
        raise TroupeError(f"cannot bind to host {args.host!r}") from None
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:  # a clear message instead of uvicorn's exit
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((args.host, args.port))
        except OSError as exc:
            raise TroupeError(f"cannot listen on {args.host}:{args.port} ({exc.strerror}); pick another --port") \
                from None
    if args.folder:
        from pathlib import Path

        from troupe.fileio import check_can_create

        check_can_create(Path(args.folder) / "job", parents=True)  # made if missing; a file is refused
    settings = ServeSettings(checkpoint=args.checkpoint, workers=args.workers, max_waiting=args.queue,
                             max_upload_mb=args.max_upload_mb, keep_minutes=args.keep_minutes,
                             max_dancers=args.max_dancers, max_seconds=args.max_seconds, root=args.folder)
    app = create_app(settings)
    if not loopback:
        print(f"warning: serving on {args.host}, reachable from other machines; there is no login")
    kept = "kept when it stops" if args.folder else "removed when it stops"
    print(f"troupe serve: open http://{args.host}:{args.port}/ (model {args.checkpoint or 'shipped'}; "
          f"jobs in {app.state.root}, {kept}; Ctrl+C stops)", flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning", access_log=False)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe serve``."""
    p = sub.add_parser("serve", help="a local web app: upload a song, get a group dance",
                       description="Serve a page where a song becomes a group dance: progress, a 3D viewer with "
                                   "the music, and downloads (mp4, BVH, glTF, npz). Binds to 127.0.0.1 unless "
                                   "--host says otherwise.")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, this machine only)")
    p.add_argument("--port", type=positive_int, default=7860, help="port (default 7860)")
    p.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    p.add_argument("--workers", type=positive_int, default=1, help="jobs that run at once (default 1)")
    p.add_argument("--queue", type=int, default=8, help="jobs that may wait; more are refused (default 8)")
    p.add_argument("--max-upload-mb", type=positive_float, default=50.0, help="largest song upload (default 50)")
    p.add_argument("--keep-minutes", type=positive_float, default=60.0,
                   help="delete a job's files this long after it ends (default 60)")
    p.add_argument("--max-dancers", type=positive_int, default=64, help="most dancers per job (default 64)")
    p.add_argument("--max-seconds", type=positive_float, default=120.0, help="most seconds of music (default 120)")
    p.add_argument("--folder", help="folder for uploads and results, left as it is when the server stops "
                                    "(default: a new temporary folder, removed when it stops)")
    p.set_defaults(func=cmd_serve)
