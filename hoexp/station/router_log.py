"""The lab router's log of refused connections and denied keys, from zenoh's own log.

Zenoh reports an ACL denial only in its log, at TRACE level of its access-control interceptor
(``<zid> on Interface(lo)+CertCommonName(viewer)+... is unauthorized to Put (ingress) on <key>``,
followed by ``Msg intercepted!`` on the same thread when a message is really dropped), and a TLS
handshake it refuses (another CA, no client certificate, plain TCP) as a WARN of its TLS link,
without the peer's address. :func:`capture_zenoh_log` turns zenoh's log on at exactly those
levels, takes it off the process's stdout (where zenoh writes it) and hands each line to a
:class:`RouterLog`, which writes one line per refused connection or denied message, rate-limited
per reason (the first 10, then every 100th, with the count so far); everything else zenoh logs
at TRACE or DEBUG is dropped, its other warnings and errors pass (rate-limited the same way).

With ``RUST_LOG`` set, zenoh logs what it says, unfiltered, and nothing is captured.
"""

from __future__ import annotations

import os
import re
import sys
import threading
from collections import Counter

__all__ = ["ZENOH_LOG", "RouterLog", "capture_zenoh_log"]

ZENOH_LOG = (
    "zenoh::net::routing::interceptor=trace,zenoh_transport::unicast::establishment::accept=debug,"
    "zenoh_link_tls=warn,warn"
)
"""Zenoh's log filter for the router: ACL decisions, accepted links (for the peer's address), warnings."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LINE = re.compile(r"^\S+\s+(?P<level>[A-Z]+)\s+(?:(?P<task>\S+)\s+)?ThreadId\((?P<thread>\d+)\)\s+(?P<rest>.*)$")
_DENIED = re.compile(
    r"(?P<zid>[0-9a-f]+) (?:on (?P<face>\S+) )?is unauthorized to (?P<action>.+?) \((?P<flow>ingress|egress)\) "
    r"on (?P<key>\S+)"
)
_NAMED = re.compile(r"(?P<zid>[0-9a-f]{8,}) on \S*CertCommonName\((?P<cn>[^)]*)\)")
_ACCEPTED = re.compile(r"New transport link accepted from (?P<zid>[0-9a-f]+) .*?dst: (?P<addr>[a-z]+/[^,\s]+)")
_HINT = re.compile(r"\s*Hint: increase the system open file limit\.?")


class RouterLog:
    """Reads zenoh's log lines (:meth:`feed`) and writes the router's own, rate-limited.

    Parameters
    ----------
    write : callable
        Takes one line (default: stderr).
    first, every : int
        Each reason's first `first` lines are written, then every `every`-th.
    """

    def __init__(self, write=None, first: int = 10, every: int = 100):
        self.write = write or (lambda text: print(text, file=sys.stderr, flush=True))
        self.first, self.every = first, every
        self.counts: Counter[tuple] = Counter()
        self._last_denial: dict[str, tuple] = {}  # thread -> (reason, line) of its last 'unauthorized'
        self._peers: dict[str, str] = {}  # zid -> address of its link
        self._names: dict[str, str] = {}  # zid -> common name of its certificate

    def _emit(self, reason: tuple, text: str) -> None:
        self.counts[reason] += 1
        n = self.counts[reason]
        if n <= self.first or n % self.every == 0:
            self.write(f"hoexp router: {text} ({n} so far)")

    def feed(self, raw: str) -> None:
        m = _LINE.match(_ANSI.sub("", raw).strip())
        if m is None:
            return
        level, thread, rest = m["level"], m["thread"], m["rest"]
        target, _, message = rest.partition(": ")
        if target.endswith("access_control"):
            named = _NAMED.search(message)
            if named is not None:
                self._names[named["zid"]] = named["cn"]
            d = _DENIED.search(message)
            self._last_denial.pop(thread, None)  # the decision just before 'Msg intercepted!' is the one
            if d is not None:
                who = self._names.get(d["zid"], "a client without certificate name")
                where = self._peers.get(d["zid"], "")
                self._last_denial[thread] = (
                    ("denied", who, d["action"], d["flow"], d["key"]),
                    f"denied {d['action']} ({d['flow']}) on {d['key']} to {who}"
                    f"{f' at {where}' if where else ''} (zenoh id {d['zid']})",
                )
            return
        if message.startswith("Msg intercepted"):
            denial = self._last_denial.pop(thread, None)
            if denial is not None:
                self._emit(*denial)
            return
        if target.endswith("establishment::accept"):
            a = _ACCEPTED.search(message)
            if a is not None:
                self._peers[a["zid"]] = a["addr"]
                if len(self._peers) > 10_000:
                    self._peers.clear()
                    self._names.clear()
            return
        if level not in ("WARN", "ERROR"):
            return
        text = _HINT.sub("", message).strip()
        if target.startswith("zenoh_link_tls"):
            self._emit(("refused", text[:80]), f"refused a connection: TLS handshake failed ({text})")
        else:
            self._emit(("zenoh", target, text[:80]), f"zenoh {level.lower()} ({target}): {text}")


def capture_zenoh_log(log: RouterLog | None = None) -> RouterLog | None:
    """Turn zenoh's log on at :data:`ZENOH_LOG` and read it (from this process's stdout, fd 1,
    which then becomes a pipe; Python's ``sys.stdout`` keeps the real one) into `log` on a daemon
    thread. Call once, before the router's session opens. None (nothing captured) if ``RUST_LOG``
    is set: zenoh then logs what it says there."""
    import zenoh

    if os.environ.get("RUST_LOG"):
        zenoh.init_log_from_env_or("warn")
        return None
    os.environ.pop("RUST_LOG", None)  # an empty one would be zenoh's filter, not ours
    log = log or RouterLog()
    sys.stdout.flush()
    read_fd, write_fd = os.pipe()
    real_stdout = os.dup(1)
    os.dup2(write_fd, 1)
    os.close(write_fd)
    sys.stdout = open(real_stdout, "w", buffering=1, encoding="utf-8", closefd=True)  # noqa: SIM115 - for the process

    def pump() -> None:
        with open(read_fd, encoding="utf-8", errors="replace") as lines:
            for line in lines:
                try:
                    log.feed(line)
                except Exception as exc:  # noqa: BLE001 - a line it cannot read never stops the router
                    log.write(f"hoexp router: a zenoh log line not understood ({exc})")

    threading.Thread(target=pump, name="zenoh-log", daemon=True).start()
    zenoh.init_log_from_env_or(ZENOH_LOG)
    return log
