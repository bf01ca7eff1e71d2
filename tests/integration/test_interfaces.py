"""The station's interfaces as contracts (docs/interfaces.md): the shipped files against what hoexp
really writes and sends, and a platform bridge written from the docs alone running a real run."""

from __future__ import annotations

import ast
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port
from google.protobuf import descriptor_pb2

from hoexp.interfaces import (
    DELIVERIES,
    DISPLAY_FRAME_FORMAT,
    DISPLAY_VALUES_FORMAT,
    INTERFACES,
    MOTION_FIELDS,
    MOTION_FORMAT,
    MOTION_SIZE,
    role_keys,
)
from hoexp.interfaces.generate import PACKAGE_DIR, check, proto_files
from hoexp.interfaces.messages import MESSAGES, schema_file
from hoexp.interfaces.proto import scalar_type_name

ROOT = Path(__file__).resolve().parents[2]
BRIDGE = ROOT / "examples" / "platform_bridge.py"


# -- the shipped files ----------------------------------------------------------------------
def test_shipped_files_are_generated_from_the_sources():
    """JSON Schemas = the pydantic models, .proto = the recording descriptors, motion.h = the layout."""
    assert check() == [], "run `python -m hoexp.interfaces` and commit the files"


def _fresh_recording_schemas(tmp_path) -> dict[str, tuple[str, bytes]]:
    """Topic -> (schema name, FileDescriptorSet) of a file written by hoexp's RunWriter, read with the plain mcap reader."""
    from mcap.reader import make_reader

    from hoexp.recording import RunWriter
    from hoexp.sim.signals import TickSample

    path = tmp_path / "fresh.mcap"
    with RunWriter(path, {"run_id": "r1", "seed": 1}, tick_rate_hz=100.0) as rec:
        rec.write_event(0.0, "run_start")
        rec.write_tick(TickSample(0, 0.0, False, *([0.0] * 16)))
        rec.write_event(0.0, "run_end")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {
        c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].data)
        for c in summary.channels.values()
    }


def test_shipped_protos_match_the_descriptors_embedded_in_a_recording(tmp_path):
    embedded = _fresh_recording_schemas(tmp_path)
    assert {t: n for t, (n, _) in embedded.items()} == {
        "/tick": "hoexp.TickSample",
        "/run/info": "hoexp.RunInfo",
        "/run/events": "foxglove.Log",
        "/display/frame": "hoexp.DisplayFrame",
    }
    sets = [data for _, data in embedded.values()]
    rendered = proto_files(sets)
    shipped = {p.relative_to(PACKAGE_DIR / "proto").as_posix() for p in (PACKAGE_DIR / "proto").rglob("*.proto")}
    assert (
        shipped
        == set(rendered)
        == {"hoexp/tick_sample.proto", "hoexp/run_info.proto", "hoexp/display_frame.proto", "foxglove/Log.proto"}
    )
    for name, text in rendered.items():
        assert (PACKAGE_DIR / "proto" / name).read_text(encoding="utf-8") == text, name
    # and independently of the renderer: the shipped text parsed back gives the descriptors' fields
    files = {fd.name: fd for data in sets for fd in descriptor_pb2.FileDescriptorSet.FromString(data).file}
    known = {f".{fd.package}.{m}" for fd in files.values() for m in _all_type_names(fd)}
    for name in shipped:
        parsed = parse_proto((PACKAGE_DIR / "proto" / name).read_text(encoding="utf-8"), known)
        assert parsed == described(files[name]), name


def _all_type_names(fd) -> list[str]:
    out = []

    def walk(msg, prefix):
        out.append(prefix + msg.name)
        out.extend(prefix + msg.name + "." + e.name for e in msg.enum_type)
        for nested in msg.nested_type:
            walk(nested, prefix + msg.name + ".")

    for msg in fd.message_type:
        walk(msg, "")
    out.extend(e.name for e in fd.enum_type)
    return out


_LABEL = {
    descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL: "",
    descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED: "repeated",
}


def described(fd) -> dict:
    """What a .proto must say about `fd`: package, imports, per message its fields, per enum its values."""
    out = {"package": fd.package, "imports": list(fd.dependency), "messages": {}, "enums": {}}

    def walk(msg, prefix):
        full = f"{prefix}.{msg.name}"
        out["messages"][full] = [
            (f.number, f.name, scalar_type_name(f.type) or f.type_name, _LABEL[f.label]) for f in msg.field
        ]
        for e in msg.enum_type:
            out["enums"][f"{full}.{e.name}"] = [(v.name, v.number) for v in e.value]
        for nested in msg.nested_type:
            walk(nested, full)

    for msg in fd.message_type:
        walk(msg, f".{fd.package}")
    return out


def parse_proto(text: str, known: set[str]) -> dict:
    """A small parser of the proto3 subset hoexp ships (package, imports, messages, enums, fields)."""
    tokens = re.findall(r'"[^"]*"|[A-Za-z_][\w.]*|-?\d+|[{};=]', re.sub(r"//[^\n]*", "", text))
    out = {"package": "", "imports": [], "messages": {}, "enums": {}}
    scopes: list[tuple[str, str]] = []  # (kind, full name)
    i = 0

    def resolve(name: str) -> str:
        if name in {scalar_type_name(t) for t in range(1, 19)} - {None}:
            return name
        scope = [s for _, s in scopes if _ == "message"][-1]
        while True:
            if f"{scope}.{name}" in known:
                return f"{scope}.{name}"
            if not scope:
                raise AssertionError(f"unknown type {name}")
            scope = scope.rpartition(".")[0]

    while i < len(tokens):
        tok = tokens[i]
        if tok == "syntax":
            assert tokens[i + 1 : i + 4] == ["=", '"proto3"', ";"]
            i += 4
        elif tok == "package":
            out["package"] = tokens[i + 1]
            i += 3
        elif tok == "import":
            out["imports"].append(tokens[i + 1].strip('"'))
            i += 3
        elif tok in ("message", "enum"):
            parent = scopes[-1][1] if scopes else f".{out['package']}"
            full = f"{parent}.{tokens[i + 1]}"
            scopes.append((tok, full))
            out["messages" if tok == "message" else "enums"][full] = []
            assert tokens[i + 2] == "{"
            i += 3
        elif tok == "}":
            scopes.pop()
            i += 1
        elif scopes and scopes[-1][0] == "enum":
            assert tokens[i + 1] == "=" and tokens[i + 3] == ";", tokens[i : i + 4]
            out["enums"][scopes[-1][1]].append((tok, int(tokens[i + 2])))
            i += 4
        else:
            label = tok if tok in ("repeated", "optional") else ""
            j = i + (1 if label else 0)
            kind, name, eq, number, semi = tokens[j : j + 5]
            assert eq == "=" and semi == ";", tokens[j : j + 5]
            out["messages"][scopes[-1][1]].append((int(number), name, resolve(kind), label))
            i = j + 5
    return out


def test_motion_header_compiles_to_the_struct_layout(tmp_path):
    """A C program built with motion.h writes a setpoint that hoexp's MOTION struct reads back."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (Debian's gcc; under CI a failure: tests/conftest.py)")
    program = tmp_path / "write.c"
    program.write_text(
        '#include <stdio.h>\n#include <string.h>\n#include "motion.h"\n'
        "int main(void) {\n"
        "  hoexp_motion_v1 m;\n  for (int i = 0; i < 16; i++) m.token[i] = (uint8_t)(i + 1);\n"
        "  m.k = 1234567890123LL; m.t = 12.34; m.yaw = -5.5; m.rate = 7.25; m.acc = -100.125;\n"
        "  fwrite(&m, 1, HOEXP_MOTION_SIZE, stdout);\n  return 0;\n}\n"
    )
    exe = tmp_path / "write"
    build = subprocess.run(
        [
            cc,
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Wpedantic",
            "-Werror",
            "-I",
            str(PACKAGE_DIR),
            str(program),
            "-o",
            str(exe),
        ],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    raw = subprocess.run([exe], capture_output=True, check=True).stdout
    assert len(raw) == MOTION_SIZE == struct.calcsize(MOTION_FORMAT) == 56
    assert struct.unpack(MOTION_FORMAT, raw) == (bytes(range(1, 17)), 1234567890123, 12.34, -5.5, 7.25, -100.125)
    offsets = [o for _, o, *_ in MOTION_FIELDS]
    assert offsets == [0, 16, 24, 32, 40, 48]


def test_every_key_hoexp_uses_is_in_the_table_and_the_lab_roles_come_from_it():
    used = set()
    for path in (ROOT / "hoexp").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) == "key":
                parts = [a.value for a in node.args[1:] if isinstance(a, ast.Constant)]
                if len(parts) == len(node.args) - 1 and parts:
                    used.add("/".join(parts))
    assert used and used <= set(INTERFACES), used - set(INTERFACES)
    from hoexp.station.lab import ROLES

    for name, role in ROLES.items():
        assert role.puts == role_keys(name) and role.tokens == role_keys(name, "token")
    assert {i.publisher for i in INTERFACES.values()} <= set(ROLES) | {"router"}  # the router's own token
    for i in INTERFACES.values():
        assert (i.kind == "token") == (i.encoding == "" == i.schema == i.delivery)
        assert i.kind == "token" or i.delivery in DELIVERIES, i.key
        if i.encoding == "application/octet-stream":
            assert i.delivery == "drop", i.key  # the per-tick streams never make the tick wait
        if i.encoding == "application/json":
            assert i.schema in MESSAGES and (PACKAGE_DIR / "json" / schema_file(i.schema)).is_file()


def test_each_put_gets_its_delivery_from_the_table_and_a_token_none():
    import zenoh

    from hoexp.station.transport import congestion_for

    for i in INTERFACES.values():
        if i.kind == "token":
            with pytest.raises(ValueError, match="not a put key"):
                congestion_for(f"hoexp/lab/{i.key}")
        else:
            assert congestion_for(f"hoexp/lab/{i.key}") == getattr(zenoh.CongestionControl, i.delivery.upper()), i.key


def test_json_schemas_use_only_what_the_check_below_understands():
    for name in MESSAGES:
        schema = json.loads((PACKAGE_DIR / "json" / schema_file(name)).read_text(encoding="utf-8"))
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema" and schema["title"] == name
        assert _keywords(schema) <= KNOWN_KEYWORDS, _keywords(schema) - KNOWN_KEYWORDS


# -- a small JSON Schema check (the subset pydantic emits; jsonschema is not a dependency) ---
KNOWN_KEYWORDS = {
    "$schema", "$id", "$defs", "$ref", "title", "description", "default", "type", "properties", "required",
    "additionalProperties", "items", "anyOf", "oneOf", "discriminator", "const", "enum", "minimum",
    "maximum", "exclusiveMinimum", "maxLength", "maxItems",
}  # fmt: skip
_TYPES = {
    "string": lambda v: isinstance(v, str),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
}


def _keywords(schema) -> set[str]:
    if isinstance(schema, list):
        return set().union(*map(_keywords, schema)) if schema else set()
    if not isinstance(schema, dict):
        return set()
    out = set(schema)
    for k, v in schema.items():
        if k in ("properties", "$defs"):
            out |= set().union(*map(_keywords, v.values())) if v else set()
        elif k not in ("discriminator", "default", "enum", "const"):
            out |= _keywords(v)
    return out


def schema_errors(value, schema, root=None, at="$") -> list[str]:
    root = root or schema
    if "$ref" in schema:
        return schema_errors(value, root["$defs"][schema["$ref"].removeprefix("#/$defs/")], root, at)
    errors = []
    if "anyOf" in schema and all(schema_errors(value, s, root, at) for s in schema["anyOf"]):
        errors.append(f"{at}: {value!r} matches none of anyOf")
    if "oneOf" in schema and sum(not schema_errors(value, s, root, at) for s in schema["oneOf"]) != 1:
        errors.append(f"{at}: {value!r} does not match exactly one of oneOf")
    if "type" in schema and not _TYPES[schema["type"]](value):
        return errors + [f"{at}: {value!r} is not of type {schema['type']}"]
    if "const" in schema and value != schema["const"]:
        errors.append(f"{at}: {value!r} != {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{at}: {value!r} not in {schema['enum']}")
    if "minimum" in schema and _TYPES["number"](value) and value < schema["minimum"]:
        errors.append(f"{at}: {value!r} < {schema['minimum']}")
    if "maximum" in schema and _TYPES["number"](value) and value > schema["maximum"]:
        errors.append(f"{at}: {value!r} > {schema['maximum']}")
    if "exclusiveMinimum" in schema and _TYPES["number"](value) and value <= schema["exclusiveMinimum"]:
        errors.append(f"{at}: {value!r} <= {schema['exclusiveMinimum']}")
    if "maxLength" in schema and isinstance(value, str) and len(value) > schema["maxLength"]:
        errors.append(f"{at}: longer than {schema['maxLength']}")
    if "maxItems" in schema and isinstance(value, list) and len(value) > schema["maxItems"]:
        errors.append(f"{at}: {len(value)} items > {schema['maxItems']}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errors += [f"{at}: missing {k!r}" for k in schema.get("required", []) if k not in value]
        for k, v in value.items():
            if k in props:
                errors += schema_errors(v, props[k], root, f"{at}.{k}")
            elif schema.get("additionalProperties") is False:
                errors.append(f"{at}: unexpected {k!r}")
    if isinstance(value, list) and "items" in schema:
        for n, v in enumerate(value):
            errors += schema_errors(v, schema["items"], root, f"{at}[{n}]")
    return errors


def _undeclared(value, schema, root=None, at="$") -> list[str]:
    """Fields a message carries that its schema does not name (allowed for receivers, not for hoexp)."""
    root = root or schema
    if "$ref" in schema:
        return _undeclared(value, root["$defs"][schema["$ref"].removeprefix("#/$defs/")], root, at)
    for alt in schema.get("oneOf", []) + schema.get("anyOf", []):
        if not schema_errors(value, alt, root, at):
            return _undeclared(value, alt, root, at)
    out = []
    if isinstance(value, dict) and "properties" in schema:
        for k, v in value.items():
            if k not in schema["properties"]:
                out.append(f"{at}.{k}")
            else:
                out += _undeclared(v, schema["properties"][k], root, f"{at}.{k}")
    if isinstance(value, list) and "items" in schema:
        for n, v in enumerate(value):
            out += _undeclared(v, schema["items"], root, f"{at}[{n}]")
    return out


def test_the_schema_check_catches_what_it_should():
    schema = json.loads((PACKAGE_DIR / "json" / "LoopStatus.v1.schema.json").read_text())
    running = dict(
        state="running",
        run_id="r",
        condition="C3",
        k=5,
        t=0.05,
        in_window=False,
        max_lateness_ms=0.2,
        platform_alive=True,
    )
    assert schema_errors(running, schema) == [] and _undeclared(running, schema) == []
    assert schema_errors({**running, "k": -1}, schema) and schema_errors({**running, "t": "0"}, schema)
    assert schema_errors({**running, "state": "flying"}, schema) and schema_errors({"state": "idle"}, schema)
    assert _undeclared({**running, "extra": 1}, schema) == ["$.extra"]
    traced = {**running, "overruns": 0, "e_trace_deg": [0.5, None] * 25, "e_trace_dt_s": 0.1}
    assert schema_errors(traced, schema) == [] and _undeclared(traced, schema) == []
    assert schema_errors({**traced, "e_trace_deg": [0.0] * 65}, schema)  # the trace is bounded
    assert schema_errors({**traced, "e_trace_dt_s": 0.0}, schema) and schema_errors({**traced, "overruns": -1}, schema)


def check_message(key: str, encoding: str, payload: bytes) -> dict:
    """One captured sample against the table: its encoding, and its payload against the shipped schema and model."""
    iface = INTERFACES[key]
    assert encoding == iface.encoding_text, (key, encoding)
    if iface.schema == "hoexp.Motion/1":
        assert len(payload) == MOTION_SIZE
        return {}
    binary = {"hoexp.DisplayValues/1": DISPLAY_VALUES_FORMAT, "hoexp.DisplayFrame/1": DISPLAY_FRAME_FORMAT}
    if iface.schema in binary:
        assert len(payload) == struct.calcsize(binary[iface.schema]), (key, len(payload))
        return {}
    value = json.loads(payload)  # strict JSON: Python's reader accepts NaN, so check the text too
    assert not re.search(rb"\bNaN\b|\bInfinity\b", payload), payload
    schema = json.loads((PACKAGE_DIR / "json" / schema_file(iface.schema)).read_text(encoding="utf-8"))
    assert schema_errors(value, schema) == [], (key, value)
    assert _undeclared(value, schema) == [], (key, value)
    MESSAGES[iface.schema].model_validate(value)
    return value


# -- real messages on loopback ----------------------------------------------------------------
def _capture(session, station="lab"):
    got: list[tuple[str, str, bytes]] = []
    lock = threading.Lock()

    def on(sample):
        with lock:
            got.append((str(sample.key_expr).split("/", 2)[2], str(sample.encoding), sample.payload.to_bytes()))

    sub = session.declare_subscriber(f"hoexp/{station}/**", on)
    return got, sub


def _hoexp(*args, endpoint):
    return [sys.executable, "-m", "hoexp", *args, "--endpoint", endpoint]


def _ready(proc, word: str, timeout_s: float = 60.0) -> None:
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if word in line:
            return
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"no {word!r}: {''.join(lines)}")


def _run_cmd(short_plan, rec, endpoint, condition="C3"):
    return _hoexp(
        "run", str(short_plan), "--subject", "1", "--condition", condition, "--kind", "measurement", "--index", "1",
        "--recordings", str(rec), endpoint=endpoint,
    )  # fmt: skip


def test_messages_of_a_real_station_match_the_shipped_schemas(short_plan, tmp_path):
    """hoexp's platform, analysis service and loop as processes on loopback: every sample they put
    carries its key's encoding, and every JSON message validates against its shipped schema."""
    from hoexp.station.transport import MOTION, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(endpoint)  # the test is the station's router; everything else connects to it
    got, _ = _capture(router)
    rec = tmp_path / "rec"
    rec.mkdir()
    procs = []
    try:
        grid = "n_a=1-2,n_be=1-2,n_ke=0-3,n_bx=0-2,n_kx=0-2"
        starts = {
            "platform ready": _hoexp("platform", str(short_plan), endpoint=endpoint),
            "analysis service ready": _hoexp(
                "analysis-service", "--out", str(tmp_path / "live"), "--recordings", str(rec), "--grid", grid,
                endpoint=endpoint,
            ),
        }  # fmt: skip
        for cmd in starts.values():  # both start at once (each takes seconds on a loaded machine)
            procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        for proc, word in zip(procs, starts):
            _ready(proc, word)
        done = subprocess.run(_run_cmd(short_plan, rec, endpoint), capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        deadline = time.monotonic() + 60
        while not any(k == "analysis/summary" for k, _, _ in list(got)) and time.monotonic() < deadline:
            time.sleep(0.2)
        # provoke the other messages: refused setpoints (bad values, wrong encoding), a bad announcement
        pub = router.declare_publisher("hoexp/lab/motion/setpoint")
        token = os.urandom(16)
        pub.put(MOTION.pack(token, 0, 0.0, math.nan, 0.0, 0.0))
        pub.put(MOTION.pack(token, 1, 0.0, 0.0, 0.0, 0.0), encoding="application/json")
        router.put("hoexp/lab/recording/closed", json.dumps({"path": "/etc/passwd"}), encoding="application/json")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            keys = [k for k, _, _ in list(got)]
            if keys.count("platform/rejected") >= 2 and "analysis/error" in keys:
                break
            time.sleep(0.1)
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=20)
        router.close()
    seen: dict[str, list] = {}
    ours = {"motion/setpoint": 0}  # the test's own puts above (no encoding, a wrong one) are not hoexp's
    for k, enc, payload in got:
        if k == "motion/setpoint" and (enc != INTERFACES[k].encoding_text):
            ours[k] += 1
            continue
        if k == "recording/closed" and b"/etc/passwd" in payload:
            continue
        seen.setdefault(k, []).append(check_message(k, enc, payload))
    assert ours["motion/setpoint"] == 2
    display_keys = {k for k in INTERFACES if k.startswith("display/")}  # no session display in this run
    assert set(seen) == set(INTERFACES) - {"platform/alive", "analysis/alive", "router/alive"} - display_keys, set(seen)
    assert len(seen["motion/setpoint"]) >= 350 and len(seen["platform/state"]) >= 350  # 100 Hz over 3.56 s
    statuses = [m["state"] for m in seen["loop/status"]]
    assert statuses.count("running") >= 15 and statuses[-1] == "idle"
    (closed,) = seen["recording/closed"]
    assert closed["status"] == "completed" and closed["run_kind"] == "measurement"
    assert seen["analysis/summary"][0]["file"].endswith("measurement-01.mcap")
    reasons = " | ".join(m["reason"] for m in seen["platform/rejected"])
    assert (
        "non-finite" in reasons
        and "encoding application/json (expected application/octet-stream;hoexp.Motion/1)" in reasons
    )
    assert any("/etc/passwd" in m["error"] for m in seen["analysis/error"])


def test_an_aborted_runs_nan_is_published_as_null():
    from hoexp.station.transport import json_bytes

    raw = json_bytes({"status": "aborted", "rms_e_deg": float("nan"), "x": [float("inf"), 1.0], "y": {"z": -math.inf}})
    assert json.loads(raw) == {"status": "aborted", "rms_e_deg": None, "x": [None, 1.0], "y": {"z": None}}


# -- a platform bridge written from the docs ---------------------------------------------------
def test_bridge_uses_nothing_of_hoexp():
    tree = ast.parse(BRIDGE.read_text(encoding="utf-8"))
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert imported - set(sys.stdlib_module_names) == {"zenoh"}


def test_the_example_bridge_is_the_platform_of_a_real_run(short_plan, tmp_path):
    """examples/platform_bridge.py (zenoh + struct, no hoexp) as a process is the platform of a
    real-time `hoexp run` of C3: the run completes, the platform returns exactly the setpoints,
    delayed, and a rogue publisher's setpoints during the run are refused."""
    from hoexp.recording import read_run
    from hoexp.station.transport import MOTION, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(endpoint)
    got, _ = _capture(router)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the bridge needs no hoexp on its path
    bridge = subprocess.Popen(
        [
            sys.executable,
            str(BRIDGE),
            "--connect",
            endpoint,
            "--rate-limit",
            "200",
            "--acc-limit",
            "5000",
        ],  # the plan's
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    stop = threading.Event()

    def rogue():  # +10 deg setpoints of another token from 1.5 s into the run
        pub = router.declare_publisher(
            "hoexp/lab/motion/setpoint", encoding=INTERFACES["motion/setpoint"].encoding_text
        )
        while not any(k == "loop/status" for k, _, _ in list(got)) and not stop.wait(0.01):
            pass
        stop.wait(1.5)
        token, k = os.urandom(16), 0
        while not stop.wait(0.01):
            pub.put(MOTION.pack(token, k, k * 0.01, 10.0, 0.0, 0.0))
            k += 1

    thread = threading.Thread(target=rogue, daemon=True)
    try:
        _ready(bridge, "bridge ready")
        thread.start()
        rec = tmp_path / "rec"
        done = subprocess.run(_run_cmd(short_plan, rec, endpoint), capture_output=True, text=True, timeout=120)
    finally:
        stop.set()
        thread.join(timeout=5)
        bridge.terminate()
        out = bridge.communicate(timeout=20)[0]
        router.close()
    assert done.returncode == 0, done.stdout + done.stderr + out
    assert json.loads(done.stdout.strip().splitlines()[-1])["status"] == "completed"
    assert bridge.returncode == 0, out  # SIGTERM ends it cleanly
    run = read_run(next(rec.rglob("measurement-01.mcap")))
    sp, pf = run.signals["setpoint_yaw"], run.signals["platform_yaw"]
    lags = np.array([next((lag for lag in range(11) if pf[k] == sp[k - lag]), -1) for k in range(50, len(pf))])
    assert np.all(lags >= 0)  # exactly the loop's setpoints (never the rogue's 10 deg), delayed
    assert 2 <= np.median(lags) <= 5, np.bincount(lags)
    states = [(enc, p) for k, enc, p in got if k == "platform/state"]
    assert len(states) > 350 and all(check_message("platform/state", enc, p) == {} for enc, p in states)
    rejected = [check_message(k, enc, p) for k, enc, p in got if k == "platform/rejected"]
    assert rejected and all("another run" in r["reason"] for r in rejected)


def test_docs_name_every_key_encoding_field_and_file():
    """docs/interfaces.md is the human side of the same table: it must not fall behind it."""
    from hoexp.station.transport import MOTION

    doc = (ROOT / "docs" / "interfaces.md").read_text(encoding="utf-8")
    for i in INTERFACES.values():
        assert f"`{i.key}`" in doc and (not i.encoding or f"`{i.encoding_text}`" in doc), i.key
        row = next(line for line in doc.splitlines() if line.startswith(f"| `{i.key}` |"))
        assert f" | {i.delivery or '—'} | " in row, row
    for name in MESSAGES:
        assert f"**`{name}`**" in doc and schema_file(name) in doc, name
        schema = json.loads((PACKAGE_DIR / "json" / schema_file(name)).read_text(encoding="utf-8"))
        fields = set(schema.get("properties", {})).union(
            *(d.get("properties", {}) for d in schema.get("$defs", {}).values())
        )
        missing = sorted(f for f in fields if f"`{f}`" not in doc)
        assert fields and not missing, (name, missing)
    for field, *_ in MOTION_FIELDS:
        assert f"`{field}`" in doc
    for path in (p.relative_to(PACKAGE_DIR).as_posix() for p in PACKAGE_DIR.rglob("*") if p.suffix in (".h", ".proto")):
        assert path in doc, path
    example = re.search(r"token\n`00 01 … 0f` is ((?:`[0-9a-f ]+`\s*)+)\.", doc)
    assert example, "the MOTION example"
    hexed = bytes.fromhex(" ".join(re.findall(r"`([0-9a-f ]+)`", example.group(1))))
    assert hexed == MOTION.pack(bytes(range(16)), 5, 0.05, 1.5, -2.0, 0.0)


@pytest.mark.parametrize("suffix", ["analysis/summary", "loop/status"])
def test_a_block_key_waits_for_a_slow_reader_and_a_drop_key_does_not(suffix):
    """The table's delivery is what zenoh does: a reader that falls behind congests the link;
    puts of a ``block`` key then wait (every message arrives), puts of a ``drop`` key are dropped
    (the tick never waits). The drop case shows that the congestion was real."""
    import zenoh

    from hoexp.station.transport import _config, key, publish_json

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    n, payload = 200, {"file": "x" * 30_000}
    received = []

    def slow(sample):
        received.append(len(sample.payload.to_bytes()))
        time.sleep(0.005)

    configs = _config("peer", [endpoint], []), _config("peer", [], [endpoint], wait_s=5.0)
    for c in configs:  # small socket buffers: the link congests after a few messages
        c.insert_json5("transport/link/tcp/so_rcvbuf", "8192")
        c.insert_json5("transport/link/tcp/so_sndbuf", "8192")
    with zenoh.open(configs[0]) as reader:
        sub = reader.declare_subscriber(key("lab", *suffix.split("/")), slow)
        with zenoh.open(configs[1]) as writer:
            deadline = time.monotonic() + 10
            while not list(writer.info.peers_zid()) and time.monotonic() < deadline:
                time.sleep(0.05)
            for _ in range(n):
                publish_json(writer, key("lab", *suffix.split("/")), payload)
            seen, deadline = -1, time.monotonic() + 30
            while seen != len(received) and len(received) < n and time.monotonic() < deadline:
                seen = len(received)
                time.sleep(0.5)  # until all arrived or none arrives any more
        sub.undeclare()
    if INTERFACES[suffix].delivery == "block":
        assert len(received) == n
    else:
        assert INTERFACES[suffix].delivery == "drop" and len(received) < n, len(received)
