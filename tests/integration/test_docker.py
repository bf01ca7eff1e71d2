"""docker/: what can be checked without a Docker engine, and the services' commands on the host."""

import json
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import ROOT, free_port
from support import wait_until

from hoexp.cli import build_parser
from hoexp.errors import ExitStatus

DOCKER = ROOT / "docker"


@pytest.fixture(scope="module")
def compose():
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def _host_path(container_path: str) -> Path:
    """Map the image's paths to the repository: /opt/hoexp -> repo, /config -> docker/config."""
    for prefix, host in (("/opt/hoexp/", ROOT), ("/config/", DOCKER / "config")):
        if container_path.startswith(prefix):
            return host / container_path[len(prefix) :]
    raise AssertionError(container_path)


def test_compose_names_existing_files_and_binds_loopback(compose):
    services = compose["services"]
    assert {"zenoh-router", "platform", "analysis-service", "dask-scheduler", "dask-worker"} <= set(services)
    for name, svc in services.items():
        build = svc.get("build")
        if build:
            assert (DOCKER / build["context"] / build["dockerfile"]).is_file()
        for vol in svc.get("volumes", []):
            src = vol.split(":")[0]
            if src.startswith("."):
                assert (DOCKER / src).exists(), (name, src)
        for port in svc.get("ports", []):
            assert port.startswith("127.0.0.1:"), (name, port)
        for arg in svc.get("command", []) + list(svc.get("environment", {}).values()):
            if isinstance(arg, str) and arg.startswith(("/config/", "/opt/hoexp/")):
                assert _host_path(arg).exists(), (name, arg)


def test_dockerfile_copies_existing_paths():
    for line in (DOCKER / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY"):
            for src in shlex.split(line)[1:-1]:
                assert (ROOT / src).exists(), src


def test_service_commands_are_valid_hoexp_commands(compose):
    parser = build_parser()
    for name in ("platform", "analysis-service"):
        args = parser.parse_args(compose["services"][name]["command"])
        assert args.command == name


@pytest.mark.parametrize("name", ["router", "service", "client"])
def test_zenoh_configs_load(name):
    import zenoh

    zenoh.Config.from_file(str(DOCKER / "config" / f"zenoh-{name}.json5"))


def _router(port):
    import zenoh

    c = zenoh.Config.from_file(str(DOCKER / "config" / "zenoh-router.json5"))
    c.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    return zenoh.open(c)


def _client_config(tmp_path, port) -> Path:
    text = (DOCKER / "config" / "zenoh-client.json5").read_text()
    path = tmp_path / "client.json5"
    path.write_text(re.sub(r"tcp/127\.0\.0\.1:7447", f"tcp/127.0.0.1:{port}", text))
    return path


def test_router_access_control_allows_only_hoexp_keys(tmp_path):
    import zenoh

    port = free_port()
    router = _router(port)
    client = zenoh.open(zenoh.Config.from_file(str(_client_config(tmp_path, port))))
    got = []
    router.declare_subscriber("**", lambda s: got.append(str(s.key_expr)))
    # put until the router's subscriber is known at the client, then the denied key and a last allowed one
    wait_until(lambda: client.put("hoexp/lab/x", b"1") or got, 30, "the router's subscriber at the client")
    client.put("elsewhere/x", b"1")
    client.put("hoexp/lab/y", b"1")  # after the denied key on the same link: it would have come first
    wait_until(lambda: "hoexp/lab/y" in got, 30, "the put after the denied key")
    assert set(got) == {"hoexp/lab/x", "hoexp/lab/y"}, got
    client.close()
    router.close()


def test_services_run_on_the_host_with_the_same_configs(tmp_path, compose):
    """The platform and the analysis service as compose starts them, against a host router."""
    import zenoh

    port = free_port()
    router = _router(port)
    cfg = str(_client_config(tmp_path, port))
    for folder in ("recordings", "reports"):  # the image makes /data/recordings and /data/reports (Dockerfile)
        (tmp_path / folder).mkdir()
    procs = []
    try:
        for name in ("platform", "analysis-service"):
            cmd = [
                str(_host_path(a)) if a.startswith("/opt/hoexp/") else a for a in compose["services"][name]["command"]
            ]
            cmd = [a.replace("/data/", str(tmp_path) + "/") for a in cmd]
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "hoexp", *cmd, "--zenoh-config", cfg],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
            )
        for p in procs:
            assert "ready" in p.stdout.readline()
        alive = []
        router.liveliness().declare_subscriber("hoexp/lab/platform/alive", lambda s: alive.append(s.kind), history=True)
        deadline = time.monotonic() + 10
        while not alive and time.monotonic() < deadline:
            time.sleep(0.05)
        assert alive and alive[0] == zenoh.SampleKind.PUT
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=20)
        router.close()


def test_analyze_on_an_existing_dask_cluster(tmp_path):
    from hoexp.experiment.headless import headless_session

    headless_session("smoke", "1", str(tmp_path / "rec"), log=lambda s: None)
    port = free_port()
    dask = Path(sys.executable).parent / "dask"
    sched = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [str(dask), "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "hoexp",
                "analyze",
                str(tmp_path / "rec"),
                "--out",
                str(tmp_path / "report"),
                "--scheduler",
                f"tcp://127.0.0.1:{port}",
                "--no-progress",
                "--grid",
                "n_a=1-3,n_be=1-3",
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        assert (tmp_path / "report" / "runs.csv").read_text().count("\n") == 5
    finally:
        worker.terminate()
        sched.terminate()
        worker.wait(timeout=20)
        sched.wait(timeout=20)


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    from hoexp.experiment.headless import headless_session

    headless_session("smoke", "1", str(tmp_path / "rec"), log=lambda s: None)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "hoexp",
            "analyze",
            str(tmp_path / "rec"),
            "--out",
            str(tmp_path / "r"),
            "--scheduler",
            f"tcp://127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        out.returncode == ExitStatus.REFUSED
        and "cannot reach the Dask scheduler" in out.stderr
        and "Traceback" not in out.stderr
    )
