"""No hoexp service opens a port on anything but loopback by default (issue 7, security)."""

import socket
import subprocess
import sys
from pathlib import Path

from conftest import free_port
from support import wait_until

from hoexp.reports.pipeline import dask_client


def _listeners() -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket on this machine, from /proc/net/tcp{,6}."""
    out = set()
    for name, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            if state != "0A":  # LISTEN
                continue
            addr_hex, port_hex = local.split(":")
            raw = bytes.fromhex(addr_hex)
            if family == socket.AF_INET:
                addr = socket.inet_ntop(family, raw[::-1])
            else:
                addr = socket.inet_ntop(family, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
            out.add((addr, int(port_hex, 16)))
    return out


def _is_loopback(addr: str) -> bool:
    return addr.startswith("127.") or addr in ("::1", "::ffff:127.0.0.1")


def test_services_listen_on_loopback_only(tmp_path):
    before = _listeners()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "hoexp", "platform", "smoke", "--endpoint", endpoint],
            stdout=subprocess.PIPE,
            text=True,
        ),
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "hoexp",
                "analysis-service",
                "--out",
                str(tmp_path),
                "--recordings",
                str(tmp_path),
                "--endpoint",
                endpoint,
            ],
            stdout=subprocess.PIPE,
            text=True,
        ),
    ]
    client = dask_client(n_workers=1)
    try:
        for p in procs:
            assert "ready" in p.stdout.readline()
        new = wait_until(lambda: _listeners() - before, 30, "the services listening")
        assert new, "the services should listen somewhere"
        assert all(_is_loopback(a) for a, _ in new), new
    finally:
        client.close()
        client.cluster.close()
        for p in procs:
            p.terminate()
            p.wait(timeout=20)
