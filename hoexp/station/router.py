"""``hoexp router``: the station's dedicated zenoh router, the one owner of its endpoint.

It listens on the station's endpoint (loopback ``tcp/127.0.0.1:7447`` by default; on a lab
network the address, TLS and access control of ``router.json5``), holds the liveliness token
``hoexp/<station>/router/alive`` and does nothing else: no plan, no worker, nothing that can
fail during a session. Every other process of the station (console, loop, platform, display,
analysis service) is a client of it, so none of them carries the others' connection. The
operator console uses a router that runs and starts this one (and restarts it) otherwise; see
docs/station.md.
"""

from __future__ import annotations

import threading

from hoexp.station.transport import endpoint_default, key, open_session

__all__ = ["Router", "serve_router"]


class Router:
    """The router's zenoh session and its token (close() gives both up)."""

    def __init__(self, endpoint: str | None, station: str, config_file: str | None = None):
        self.endpoint = endpoint or endpoint_default()
        self.station = station
        self.token_key = key(station, "router", "alive")
        self.session = open_session(self.endpoint, config_file, mode="router")
        self.token = self.session.liveliness().declare_token(self.token_key)

    @property
    def zid(self) -> str:
        return str(self.session.info.zid())

    def close(self) -> None:
        try:
            self.token.undeclare()
        finally:
            self.session.close()


def serve_router(endpoint: str | None, station: str, config_file: str | None, stop: threading.Event, say=print) -> int:
    """Run the router until `stop` is set (or Ctrl-C); 0."""
    router = Router(endpoint, station, config_file)
    where = config_file or router.endpoint
    say(f"router ready: {where}, station {station}, token {router.token_key} (zenoh id {router.zid})")
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    finally:
        router.close()
    say("router stopped")
    return 0
