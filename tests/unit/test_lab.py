"""The lab network's roles, access control and certificates (``hoexp lab-config``)."""

import json
import shutil
import subprocess

import pytest

from hoexp.errors import HoexpError
from hoexp.station.lab import ROLES, access_control, make_lab


def test_each_station_key_is_put_by_exactly_one_role_and_reads_are_for_every_role():
    acl = access_control("simona")
    assert acl["default_permission"] == "deny" and acl["enabled"]
    puts = {}
    for rule in acl["rules"]:
        if "put" in rule["messages"] and rule["flows"] == ["ingress"]:
            for k in rule["key_exprs"]:
                puts.setdefault(k, []).append(rule["id"])
    assert puts == {
        "hoexp/simona/motion/setpoint": ["loop-put"],
        "hoexp/simona/loop/status": ["loop-put"],
        "hoexp/simona/recording/closed": ["loop-put"],
        "hoexp/simona/display/screen": ["loop-put"],
        "hoexp/simona/display/values": ["loop-put"],
        "hoexp/simona/display/frame": ["display-put"],
        "hoexp/simona/platform/state": ["platform-put"],
        "hoexp/simona/platform/rejected": ["platform-put"],
        "hoexp/simona/analysis/summary": ["analysis-put"],
        "hoexp/simona/analysis/error": ["analysis-put"],
    }
    tokens = [r for r in acl["rules"] if r["flows"] == ["ingress"] and "liveliness_token" in r["messages"]]
    assert [(r["id"], r["key_exprs"]) for r in tokens] == [
        ("platform-token", ["hoexp/simona/platform/alive"]),
        ("analysis-token", ["hoexp/simona/analysis/alive"]),
        ("display-token", ["hoexp/simona/display/alive"]),
    ]
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects["lab"] == sorted(ROLES) and subjects["loop"] == ["loop"]
    assert all(k.startswith("hoexp/simona/") for r in acl["rules"] for k in r["key_exprs"])


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
def test_lab_config_makes_certificates_signed_by_its_ca_with_role_names(tmp_path):
    files = {p.name for p in make_lab(tmp_path / "lab", "198.18.0.1", station="simona")}
    assert {"ca.pem", "ca.key", "router.json5", "loop.pem", "viewer.json5"} <= files
    lab = tmp_path / "lab"
    for role in [*ROLES, "router"]:
        verify = subprocess.run(["openssl", "verify", "-CAfile", "ca.pem", f"{role}.pem"], cwd=lab, capture_output=True)
        assert verify.returncode == 0, verify.stderr
        subject = subprocess.run(["openssl", "x509", "-noout", "-subject", "-in", f"{role}.pem"], cwd=lab,
                                 capture_output=True, text=True).stdout  # fmt: skip
        assert subject.strip().endswith(f"CN = {role}")
        assert (lab / f"{role}.key").stat().st_mode & 0o077 == 0  # private keys: owner only
    text = subprocess.run(["openssl", "x509", "-noout", "-text", "-in", "router.pem"], cwd=lab,
                          capture_output=True, text=True).stdout  # fmt: skip
    assert "IP Address:198.18.0.1" in text
    loop = json.loads(
        "".join(line for line in (lab / "loop.json5").read_text().splitlines(True) if not line.startswith("//"))
    )
    assert loop["connect"]["endpoints"] == ["tls/198.18.0.1:7447"] and loop["transport"]["link"]["tls"]["enable_mtls"]
    with pytest.raises(HoexpError, match="never overwritten"):
        make_lab(lab, "198.18.0.1")
    with pytest.raises(HoexpError, match="IP address or host name"):
        make_lab(tmp_path / "other", "tcp/1.2.3.4")


def test_a_config_naming_a_missing_certificate_is_one_clear_error(tmp_path):
    from hoexp.station.transport import open_session

    config = tmp_path / "loop.json5"
    config.write_text('{mode: "client", connect: {endpoints: ["tls/127.0.0.1:1"]}, '
                      'transport: {link: {tls: {root_ca_certificate: "./ca.pem"}}}}')  # fmt: skip
    with pytest.raises(HoexpError, match=r"root_ca_certificate names .*ca\.pem, which does not exist"):
        open_session(config_file=str(config))


def test_a_failing_openssl_leaves_no_half_made_lab(tmp_path):
    from hoexp.errors import FaultError
    from hoexp.station.lab import make_lab

    with pytest.raises(FaultError, match=r"openssl req failed \(exit 1\): no message"):
        make_lab(tmp_path / "lab", "192.0.2.1", openssl="false")  # exits 1 without a word
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a temporary one (nor a ca.key)


def test_the_help_and_docs_list_every_role_of_the_one_table():
    """`hoexp lab-config --help` and docs/security.md's table name exactly the roles (and keys) of ROLES."""
    import re
    from pathlib import Path

    from hoexp.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    description = " ".join(sub.choices["lab-config"].description.split())
    assert f"per role ({', '.join(ROLES)})" in description, description
    doc = (Path(__file__).resolve().parents[2] / "docs" / "security.md").read_text(encoding="utf-8")
    rows = {}
    for line in doc.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| `") and len(cells) == 3:
            rows[cells[0].strip("`")] = cells[2]
    assert list(rows) == list(ROLES), rows
    for name, role in ROLES.items():
        keys = re.findall(r"`([^`]+)`", rows[name])
        tokens = re.findall(r"liveliness token `([^`]+)`", rows[name])
        assert sorted(k for k in keys if k not in tokens) == sorted(role.puts), name
        assert sorted(tokens) == sorted(role.tokens), name


def test_the_router_log_reports_real_denials_only_rate_limited():
    from hoexp.station.router_log import RouterLog

    out = []
    log = RouterLog(out.append, first=2, every=3)
    acl = "2026-01-01T00:00:00Z TRACE rx-0 ThreadId(8) zenoh::net::routing::interceptor::access_control: "
    face = "ab12cd34ef56 on Interface(lo)+CertCommonName(viewer)+Transport(Tls)+ab12cd34ef56"
    log.feed(acl + "ACL (ingress): caching permissions for `hoexp/lab/x` ...")
    log.feed(acl + f"{face} is unauthorized to Reply (ingress) on hoexp/lab/x")  # cached, not a denial
    log.feed(acl + f"{face} is authorized to Query (ingress) on hoexp/lab/x")
    for _ in range(6):
        log.feed(acl + "Using cached result: ab12cd34ef56 is unauthorized to Put (ingress) on hoexp/lab/x")
        log.feed("2026-01-01T00:00:00Z TRACE rx-0 ThreadId(8) zenoh::net::routing::interceptor: Msg intercepted!")
    log.feed("\x1b[2m2026\x1b[0m  WARN acc-0 ThreadId(5) zenoh_link_tls::unicast: received fatal alert: BadCertificate."
             " Hint: increase the system open file limit.")  # fmt: skip
    log.feed("2026 DEBUG ThreadId(1) zenoh::net::runtime: chatter")
    assert [line.rsplit(" (", 1)[1] for line in out[:4]] == ["1 so far)", "2 so far)", "3 so far)", "6 so far)"]
    assert all("denied Put (ingress) on hoexp/lab/x to viewer" in line for line in out[:4])
    assert (
        out[4]
        == "hoexp router: refused a connection: TLS handshake failed (received fatal alert: BadCertificate.) (1 so far)"
    )
    assert len(out) == 5


def test_the_shipped_service_files_run_real_hoexp_commands():
    """docs/systemd/*.service: each ExecStart is a hoexp command line its parser accepts, with the
    role's zenoh config; the analysis service reads only inside its --recordings root."""
    import shlex
    from pathlib import Path

    from hoexp.cli import build_parser

    folder = Path(__file__).resolve().parents[2] / "docs" / "systemd"
    units = {p.stem: p.read_text(encoding="utf-8") for p in folder.glob("*.service")}
    assert set(units) == {"hoexp-router", "hoexp-platform", "hoexp-analysis"}
    for name, text in units.items():
        line = next(x for x in text.splitlines() if x.startswith("ExecStart="))
        argv = shlex.split(line.removeprefix("ExecStart="))
        assert argv[0].endswith("/bin/hoexp"), line
        args = build_parser().parse_args(argv[1:])
        role = name.removeprefix("hoexp-")
        assert args.zenoh_config == f"/etc/hoexp/lab/{'router' if role == 'router' else role}.json5", line
        assert "Restart=on-failure" in text and "NoNewPrivileges=yes" in text and "User=hoexp" in text
    analysis = build_parser().parse_args(
        shlex.split(units["hoexp-analysis"].split("ExecStart=")[1].splitlines()[0])[1:]
    )
    assert f"ReadOnlyPaths=/etc/hoexp {analysis.recordings}" in units["hoexp-analysis"]
