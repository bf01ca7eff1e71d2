"""``hoexp router`` (the station's dedicated zenoh router, on loopback or a lab network) and
``hoexp lab-config``: a station spread over a lab network (TLS with a certificate per role, the
router's access control; docs/security.md)."""

from __future__ import annotations

from hoexp.cli.common import zenoh_args
from hoexp.errors import UsageError


def add_parsers(sub) -> None:
    p = sub.add_parser(
        "router",
        help="the station's zenoh router: owns the endpoint, every other process is its client",
        description="Listens on the station's endpoint and holds the token hoexp/<station>/router/alive; does "
        "nothing else, so no other process carries the station's connection. The console starts one if none runs. "
        "On a lab network give the router's config (TLS, access control by role). See docs/station.md.",
    )
    zenoh_args(p)
    p.set_defaults(func=cmd_router, extra="station")

    from hoexp.station.lab import ROLES

    p = sub.add_parser(
        "lab-config",
        help="make a lab's CA, a certificate per role and the zenoh configs (openssl)",
        description="Writes OUT/ca.pem, ca.key (keep it off the station machines), router.{key,pem,json5} and, per "
        f"role ({', '.join(ROLES)}), <role>.{{key,pem,json5}}. Copy ca.pem and a role's three files to "
        "each machine; see docs/security.md.",
    )
    p.add_argument("out", metavar="OUT", help="new folder for the lab's keys and configs (never overwritten)")
    p.add_argument(
        "--router", required=True, metavar="HOST", help="IP address or host name the machines use to reach the router"
    )
    p.add_argument(
        "--port", type=int, default=7447, metavar="PORT", help="the router's TCP port, 1-65535 (default: %(default)s)"
    )
    p.add_argument(
        "--station", default="lab", metavar="NAME", help="station name in the zenoh keys (default: %(default)s)"
    )
    p.add_argument(
        "--days",
        type=int,
        default=825,
        metavar="DAYS",
        help="validity of the role certificates, days (default: %(default)s)",
    )
    p.set_defaults(func=cmd_lab_config)


def cmd_router(args) -> int:
    import signal
    import threading

    from hoexp.station.router import serve_router

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    if args.zenoh_config:  # a lab network's router: refused connections and denied keys, one line each, rate-limited
        from hoexp.station.router_log import capture_zenoh_log

        capture_zenoh_log()
    return serve_router(args.endpoint, args.station, args.zenoh_config, stop, lambda text: print(text, flush=True))


def cmd_lab_config(args) -> int:
    from hoexp.station.lab import ROLES, make_lab

    if not 0 < args.port < 65536 or args.days < 1:
        raise UsageError("--port must be 1-65535 and --days at least 1")
    make_lab(args.out, args.router, port=args.port, station=args.station, days=args.days)
    print(f"lab configuration for station {args.station!r} in {args.out}:")
    print(
        f"  router machine ({args.router}): ca.pem router.key router.pem router.json5  ->  hoexp router --zenoh-config router.json5"
    )
    for role, spec in ROLES.items():
        print(
            f"  {role:<9} ({spec.processes}): ca.pem {role}.key {role}.pem {role}.json5  ->  --zenoh-config {role}.json5"
        )
    print("  ca.key signs new certificates: keep it off the station machines")
    return 0
