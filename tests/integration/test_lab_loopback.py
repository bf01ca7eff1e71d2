"""A lab's router on loopback with the certificates of ``hoexp lab-config`` (openssl): the router
logs refused connections and denied keys (one line each, rate-limited), and the example platform
bridge finds a config's certificates from any folder, or says in one line why it cannot."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time

import pytest
from conftest import ROOT, free_port
from support import wait_until

pytestmark = pytest.mark.skipif(
    __import__("shutil").which("openssl") is None, reason="certificates need openssl (hoexp lab-config)"
)
BRIDGE = ROOT / "examples" / "platform_bridge.py"


def _ready(proc, word, timeout=30):
    lines, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if word in line:
            return
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"no {word!r}: " + "".join(lines) + (proc.stderr.read() if proc.stderr else ""))


@pytest.fixture()
def lab(tmp_path):
    """A lab folder at tmp/m/platform (as in the issue) and its router running from another folder."""
    from hoexp.station.lab import make_lab

    folder = tmp_path / "m" / "platform"
    make_lab(folder, "127.0.0.1", port=free_port())
    port = int(re.search(r"tls/0\.0\.0\.0:(\d+)", (folder / "router.json5").read_text()).group(1))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    err = open(tmp_path / "router.err", "w+")  # noqa: SIM115 - read after the router ends
    router = subprocess.Popen(
        [sys.executable, "-m", "hoexp", "router", "--zenoh-config", str(folder / "router.json5")],
        stdout=subprocess.PIPE,
        stderr=err,
        text=True,
        cwd=elsewhere,
        env={**{k: v for k, v in os.environ.items() if k != "RUST_LOG"}, "PYTHONPATH": str(ROOT)},
    )
    _ready(router, "router ready")
    yield folder, port, router, tmp_path / "router.err"
    router.terminate()
    router.communicate(timeout=20)
    err.close()


def _router_lines(path, pattern, want, timeout=10):
    deadline = time.monotonic() + timeout
    while True:
        lines = [line for line in path.read_text().splitlines() if re.search(pattern, line)]
        if len(lines) >= want or time.monotonic() > deadline:
            return lines
        time.sleep(0.1)


def test_the_router_logs_denied_keys_and_refused_connections_rate_limited(lab, tmp_path):
    from hoexp.station.lab import make_lab
    from hoexp.station.transport import open_session

    folder, port, router, err = lab
    # a viewer (valid certificate, no right to put) sends 250 setpoints and a key outside the station
    viewer = open_session(config_file=str(folder / "viewer.json5"))
    for _ in range(250):
        viewer.put("hoexp/lab/motion/setpoint", b"\x00" * 56)
        time.sleep(0.002)
    viewer.put("elsewhere/key", b"x")
    wait_until(lambda: _router_lines(err, "denied Put \\(ingress\\) on elsewhere/key", 1, 0), 30, "the last put denied")
    viewer.close()
    denied = _router_lines(err, r"denied Put \(ingress\) on hoexp/lab/motion/setpoint to viewer", 12)
    counts = [int(re.search(r"\((\d+) so far\)", line).group(1)) for line in denied]
    assert counts[:10] == list(range(1, 11)) and set(counts[10:]) <= {100, 200}, denied  # 10, then every 100th
    assert len(denied) <= 12 and "at tls/127.0.0.1:" in denied[0], denied
    assert _router_lines(err, r"denied Put \(ingress\) on elsewhere/key to viewer", 1)
    # a loop certificate of another CA, and plain bytes on the TLS port: refused, one line each
    make_lab(tmp_path / "other", "127.0.0.1", port=port)
    with pytest.raises(Exception, match="cannot open zenoh"):
        open_session(config_file=str(tmp_path / "other" / "loop.json5"))
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(b"GET / HTTP/1.0\r\n\r\n")
        wait_until(lambda: len(_router_lines(err, "TLS handshake failed", 2, 0)) >= 2, 30, "the plain bytes refused")
    refused = _router_lines(err, r"refused a connection: TLS handshake failed", 2)
    assert len(refused) >= 2 and all("Hint" not in line for line in refused), err.read_text()
    text = err.read_text()
    assert "Traceback" not in text and "is authorized" not in text and "TRACE" not in text, text[:2000]
    assert router.poll() is None


def test_the_bridge_finds_a_config_s_certificates_from_any_folder(lab, tmp_path):
    """`platform_bridge.py --zenoh-config m/platform/platform.json5` from the folder above the lab:
    its certificates are found beside the config, the platform's token reaches the loop."""
    from hoexp.station.transport import open_session

    folder, _, _, _ = lab
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the bridge needs no hoexp
    bridge = subprocess.Popen(
        [sys.executable, str(BRIDGE), "--zenoh-config", "m/platform/platform.json5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    try:
        _ready(bridge, "bridge ready")
        loop = open_session(config_file=str(folder / "loop.json5"))
        try:
            deadline = time.monotonic() + 10
            while not list(loop.liveliness().get("hoexp/lab/platform/alive", timeout=1.0)):
                assert time.monotonic() < deadline, "the bridge's platform/alive never reached the loop"
        finally:
            loop.close()
    finally:
        bridge.terminate()
        out, errs = bridge.communicate(timeout=20)
    assert bridge.returncode == 0 and "Traceback" not in errs, errs


def _bridge_error(args, cwd):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, str(BRIDGE), *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=60)  # fmt: skip
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("platform_bridge: "), done.stderr
    return lines[0]


def test_the_bridge_says_in_one_line_which_file_it_cannot_use(tmp_path):
    from hoexp.station.lab import make_lab

    folder = tmp_path / "m" / "platform"
    make_lab(folder, "127.0.0.1", port=free_port())  # no router runs on its port
    assert "m/nope.json5: not a readable zenoh config" in _bridge_error(["--zenoh-config", "m/nope.json5"], tmp_path)
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    (lonely / "platform.json5").write_text((folder / "platform.json5").read_text())  # without its certificates
    line = _bridge_error(["--zenoh-config", "lonely/platform.json5"], tmp_path)
    assert re.search(r"lonely/platform.json5: transport/link/tls/root_ca_certificate names .*lonely/ca\.pem, which does "
                     r"not exist", line), line  # fmt: skip
    line = _bridge_error(["--zenoh-config", "m/platform/platform.json5"], tmp_path)
    assert "m/platform/platform.json5: cannot open zenoh; is the router running" in line, line
