"""A station across hosts: router, platform, analysis service, loop and a rogue host, each in its own
network namespace on one bridge (198.18.0.0/24, the benchmarking range), with the certificates and
configs of ``hoexp lab-config``. Needs root and iproute2; skipped (saying so) without them.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap

import pytest

from hoexp.recording import read_run

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None or shutil.which("openssl") is None,
    reason="network namespaces need root and iproute2; certificates need openssl",
)

HOSTS = {"router": 1, "platform": 2, "analysis": 3, "loop": 4, "rogue": 5}


@pytest.fixture()
def lab_net():
    """Five hosts on a bridge: {host: (namespace, address)}."""
    tag = f"hx{os.getpid() % 10000}"
    lan = f"{tag}-lan"

    def ip(*args):
        proc = subprocess.run(["ip", *args], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {proc.stderr.strip()}")

    made = []
    try:
        ip("netns", "add", lan)
        made.append(lan)
        ip("-n", lan, "link", "add", "br0", "type", "bridge")
        ip("-n", lan, "link", "set", "br0", "up")
        hosts = {}
        for name, n in HOSTS.items():
            ns, dev = f"{tag}-{name}", f"{tag}{n}"
            ip("netns", "add", ns)
            made.append(ns)
            ip("link", "add", dev, "type", "veth", "peer", "name", f"{dev}p")
            ip("link", "set", dev, "netns", ns)
            ip("link", "set", f"{dev}p", "netns", lan)
            ip("-n", ns, "link", "set", dev, "name", "eth0")
            ip("-n", ns, "addr", "add", f"198.18.0.{n}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", lan, "link", "set", f"{dev}p", "master", "br0", "up")
            hosts[name] = (ns, f"198.18.0.{n}")
    except RuntimeError as err:
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        pytest.skip(f"cannot make network namespaces here: {err}")
    yield hosts
    for ns in made:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def _in(ns: str, *cmd: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, *cmd], text=True, **kw)


def _hoexp(ns: str, *args: str) -> subprocess.Popen:
    return _in(ns, sys.executable, "-m", "hoexp", *args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _ready(proc: subprocess.Popen, word: str) -> None:
    line = proc.stdout.readline()
    assert word in line, line + proc.stdout.read() if proc.poll() is not None else line


ROGUE = textwrap.dedent(
    """
    import json, os, socket, sys, threading, time
    import zenoh
    from hoexp.station.transport import MOTION, open_session
    from hoexp.errors import HoexpError
    lab, foreign, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    out = {}
    with socket.create_connection(("198.18.0.1", 7447), timeout=5):  # the router listens and is reachable:
        out["port"] = "open"  # what follows is the router refusing, not a missing route or listener
    try:  # a host with a certificate of its own CA
        open_session(config_file=foreign).close(); out["foreign_ca"] = "connected"
    except HoexpError as err:
        out["foreign_ca"] = str(err)
    cfg = zenoh.Config()  # a host without TLS, straight at the router's port
    cfg.insert_json5("mode", '"client"'); cfg.insert_json5("connect/endpoints", '["tcp/198.18.0.1:7447"]')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    try:
        zenoh.open(cfg).close(); out["plain_tcp"] = "connected"
    except zenoh.ZError as err:
        out["plain_tcp"] = str(err)
    # A colleague's laptop with a valid viewer certificate: may read, must not move anything.
    s = open_session(config_file=lab)  # reads (a session of its own: zenoh delivers a session's own puts locally)
    w = open_session(config_file=lab)  # writes
    seen = {"setpoint": 0, "state": 0, "rejected": 0, "summary": 0}
    def count(name):
        return lambda sample: seen.__setitem__(name, seen[name] + 1)
    s.declare_subscriber("hoexp/lab/motion/setpoint", count("setpoint"))
    s.declare_subscriber("hoexp/lab/platform/state", count("state"))
    s.declare_subscriber("hoexp/lab/platform/rejected", count("rejected"))
    s.declare_subscriber("hoexp/lab/analysis/summary", count("summary"))
    errors = []
    s.declare_subscriber("hoexp/lab/analysis/error", lambda sample: errors.append(json.loads(sample.payload.to_bytes())))
    w.liveliness().declare_token("hoexp/lab/platform/alive")
    print("rogue ready " + json.dumps(out), flush=True)
    token, k, t0 = os.urandom(16), 0, time.monotonic()
    while time.monotonic() - t0 < seconds:
        w.put("hoexp/lab/motion/setpoint", MOTION.pack(token, k, k * 0.01, 10.0, 0.0, 0.0))
        w.put("hoexp/lab/platform/state", MOTION.pack(token, k, k * 0.01, 10.0, 0.0, 0.0))
        if k % 100 == 0:
            w.put("hoexp/lab/recording/closed", json.dumps({"path": "/etc/passwd", "status": "completed"}).encode())
            w.put("hoexp/lab/analysis/summary", json.dumps({"forged": True}).encode())
        k += 1
        time.sleep(0.01)
    time.sleep(1.0)
    seen["errors"] = errors
    print("rogue done " + json.dumps(seen), flush=True)
    w.close()
    s.close()
    """
)


def _foreign_ca(tmp_path):
    """A certificate with the right common name ('loop') from a CA the lab never made."""
    from hoexp.station.lab import make_lab

    files = make_lab(tmp_path / "foreign", "198.18.0.1")
    return next(p for p in files if p.name == "loop.json5")


def test_station_across_hosts_with_certificates_and_roles(lab_net, short_plan, tmp_path):
    lab = tmp_path / "lab"
    made = subprocess.run(
        [sys.executable, "-m", "hoexp", "lab-config", str(lab), "--router", lab_net["router"][1]],
        capture_output=True,
        text=True,
    )
    assert made.returncode == 0, made.stderr
    foreign = _foreign_ca(tmp_path)
    recordings, reports = tmp_path / "recordings", tmp_path / "reports"
    recordings.mkdir()  # the lab's share: the service refuses a recordings root that is not there

    def loop_run(index: int) -> subprocess.Popen:  # `hoexp run` on the loop's host, with the loop's certificate
        cmd = ["run", str(short_plan), "--subject", "1", "--condition", "C3", "--kind", "measurement"]
        cmd += ["--index", str(index), "--recordings", str(recordings), "--zenoh-config", str(lab / "loop.json5")]
        return _in(
            lab_net["loop"][0], sys.executable, "-m", "hoexp", *cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )

    procs = []
    try:
        router = _hoexp(lab_net["router"][0], "router", "--zenoh-config", str(lab / "router.json5"))
        procs.append(router)
        _ready(router, "router ready")
        platform = _hoexp(
            lab_net["platform"][0], "platform", str(short_plan), "--zenoh-config", str(lab / "platform.json5")
        )
        procs.append(platform)
        _ready(platform, "platform ready")
        service = _hoexp(
            lab_net["analysis"][0],
            "analysis-service",
            "--recordings",
            str(recordings),
            "--out",
            str(reports),
            "--zenoh-config",
            str(lab / "analysis.json5"),
        )
        procs.append(service)
        _ready(service, "ready")
        rogue = _in(
            lab_net["rogue"][0],
            sys.executable,
            "-c",
            ROGUE,
            str(lab / "viewer.json5"),
            str(foreign),
            "25",
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        procs.append(rogue)
        line = rogue.stdout.readline()
        assert line.startswith("rogue ready"), line + rogue.stderr.read()
        # Both hosts reach the router's open port and are turned away there (the router's log below says why);
        # zenoh tells a client only that it could not connect.
        tried = json.loads(line.split(" ", 2)[2])
        assert tried["port"] == "open", tried
        assert "does it accept this certificate?" in tried["foreign_ca"], tried
        assert "Unable to connect to any of [Single(tls/198.18.0.1:7447)]" in tried["foreign_ca"], tried
        assert tried["plain_tcp"].startswith("Unable to connect to any of [Single(tcp/198.18.0.1:7447)]"), tried

        loop = loop_run(1)
        out, err = loop.communicate(timeout=120)
        result = json.loads(out.strip().splitlines()[-1])
        assert loop.returncode == 0 and result["status"] == "completed", (out, err)
        run = read_run(result["path"])
        sp, yaw = run.signals["setpoint_yaw"], run.signals["platform_yaw"]
        assert run.complete
        # The platform returned exactly the loop's setpoints, delayed: never one of the rogue's +10 deg.
        assert all(any(yaw[k] == sp[k - lag] for lag in range(11)) for k in range(50, len(yaw)))

        rest, _ = rogue.communicate(timeout=60)
        seen = json.loads(rest.strip().splitlines()[-1].split(" ", 2)[2])
        assert seen["setpoint"] > 100 and seen["state"] > 100  # the viewer reads the station's traffic ...
        assert seen["rejected"] == 0  # ... and none of its setpoints reached the platform (it reports foreign ones)
        # The service got the loop's announcement (not the forged ones) and published what it found: the test
        # plan's 2.56 s window is too short to identify, which it says on analysis/error (a real summary needs a
        # full-length run). The forged summaries went nowhere.
        assert seen["summary"] == 0
        assert [e.get("path") for e in seen["errors"]] == [result["path"]], seen["errors"]

        # Without the real platform, the rogue's liveliness token does not stand in for it.
        platform.terminate()
        platform.wait(timeout=10)
        again = loop_run(2)
        out, err = again.communicate(timeout=60)
        assert again.returncode != 0 and "no motion platform is alive" in err, (out, err)
        router.terminate()
        router_log = router.communicate(timeout=20)[0]
        # The router refused three TLS handshakes, one per attempt: the bare TCP probe (closed at once), the
        # foreign CA's certificate, and zenoh spoken in plain TCP to the TLS port; and it denied the viewer's keys.
        refused = re.findall(r"refused a connection: TLS handshake failed \((.*)\) \(\d+ so far\)", router_log)
        assert set(refused) == {
            "tls handshake eof.",
            "received fatal alert: DecryptError.",
            "received corrupt message of type InvalidContentType.",
        }, router_log
        for key in ("motion/setpoint", "platform/state", "recording/closed", "analysis/summary"):
            assert f"denied Put (ingress) on hoexp/lab/{key} to viewer at tls/198.18.0.5:" in router_log, key
        assert "denied Liveliness Token (ingress) on hoexp/lab/platform/alive to viewer" in router_log
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
