"""Zenoh sessions and key expressions of a hoexp station (the one place they are defined).

Defaults are loopback-only: multicast and gossip scouting off, and one endpoint
``tcp/127.0.0.1:7447``, where the station's router listens: ``hoexp router`` (the dedicated
router, :mod:`hoexp.station.router`, which the operator console starts if none runs). Every
other process connects to it in client mode, so none of them carries the others' connection:
one that dies takes only itself down, and clients reconnect by themselves to a router that is
started again. How a process opens its session (:data:`MODE_ENV`):

* ``auto`` (the default, a command started by hand): a client of the running router; if nothing
  listens on the endpoint, it becomes the router itself (as every version before did), so that a
  station of standalone commands needs no extra process. The console then finds no dedicated
  router and says so (docs/station.md): start ``hoexp router`` first for a station by hand.
* ``client`` (every process the console starts): a client only, waiting up to
  :data:`CLIENT_WAIT_S` for the router; never the router, so a child started while the router is
  being restarted cannot take the endpoint.
* ``router`` (``hoexp router``): listen on the endpoint, refused if it is taken.

A zenoh config file (``--zenoh-config`` / ``HOEXP_ZENOH_CONFIG``) replaces all of this, for
example to point every process at a router that spans machines (see docs/security.md for access
control).

Key expressions, their publishers, encodings and schemas: the one table
:data:`hoexp.interfaces.INTERFACES` (docs/interfaces.md; who may put each on a lab network:
:mod:`hoexp.station.lab`). Every put goes through :func:`declare_publisher` or
:func:`publish_json`, which take the key's zenoh encoding from that table
(``application/octet-stream;hoexp.Motion/1`` for the binary :data:`MOTION` setpoints and states,
``application/json;hoexp.<Message>/1`` for JSON); receivers check it with
:func:`encoding_problem` (a sample without an encoding, ``zenoh/bytes``, is accepted).

=====================================  ==============  ==================================
key                                    payload         meaning
=====================================  ==============  ==================================
``hoexp/<station>/motion/setpoint``    :data:`MOTION`  run token, k, t, yaw deg, rate deg/s, acc deg/s^2
``hoexp/<station>/platform/state``     :data:`MOTION`  token and k of the setpoint applied, t, yaw, rate, acc
``hoexp/<station>/platform/alive``     liveliness      token held while the platform runs
``hoexp/<station>/platform/rejected``  JSON            {reason, k, count}: setpoints the platform refused
``hoexp/<station>/loop/status``        JSON            the running run's state, 5 Hz
``hoexp/<station>/recording/closed``   JSON            {path, plan, subject, condition, run_id, status, ...}
``hoexp/<station>/display/screen``     JSON            the participant's screen: countdown, tracking, feedback, ...
``hoexp/<station>/display/values``     48 bytes        k, t, e, f_t, x, publication time: every tick (session display)
``hoexp/<station>/display/frame``      40 bytes        per frame drawn: frame, k shown, flip and publication times
``hoexp/<station>/display/alive``      liveliness      token held while ``hoexp display`` runs
``hoexp/<station>/analysis/summary``   JSON            critical c, selected orders and VAF per c
``hoexp/<station>/analysis/error``     JSON            {path, error}
``hoexp/<station>/router/alive``       liveliness      token held while ``hoexp router`` runs
=====================================  ==============  ==================================
"""

from __future__ import annotations

import functools
import json
import math
import os
import struct

from hoexp.errors import HoexpError
from hoexp.interfaces import DELIVERIES, INTERFACES, MOTION_FORMAT, encoding_text
from hoexp.plan.names import check_name

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_STATION = "lab"
MODE_ENV = "HOEXP_ZENOH_MODE"
"""How :func:`open_session` opens a loopback session: ``auto`` (unset), ``client`` or ``router``."""
MODES = ("auto", "client", "router")
CLIENT_WAIT_S = 10.0
"""How long a ``client`` waits for the station's router (one being restarted takes a second or two)."""
_RETRY = {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2}
"""Reconnection to a router that went away: tried every 0.2-1 s (zenoh's default backs off to 4 s)."""
MOTION = struct.Struct(MOTION_FORMAT)
"""Setpoints (loop -> platform) and states (platform -> loop), 56 bytes little-endian: the run's
16-byte token, the tick k (of the setpoint; in a state, of the setpoint applied last), the run
time t of that tick in s (NaN in a state re-published without a new setpoint), yaw deg, rate
deg/s, acc deg/s^2 (:data:`hoexp.interfaces.MOTION_FIELDS`)."""


def endpoint_default() -> str:
    return os.environ.get("HOEXP_ZENOH_ENDPOINT", DEFAULT_ENDPOINT)


def key(station: str, *parts: str) -> str:
    """``hoexp/<station>/<parts...>`` with a checked station name."""
    check_name("station name", station)
    return "/".join(("hoexp", station) + parts)


def _config(mode: str, listen: list[str], connect: list[str], wait_s: float = 0.0):
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    if connect:
        c.insert_json5("connect/timeout_ms", json.dumps(int(wait_s * 1000)))
        c.insert_json5("connect/retry", json.dumps(_RETRY))
    return c


_TLS_FILES = (
    "root_ca_certificate",
    "listen_private_key",
    "listen_certificate",
    "connect_private_key",
    "connect_certificate",
)


def _resolve_tls_paths(config, folder: str, config_file: str) -> None:
    """Relative certificate paths in a config are relative to the config file (so a lab's folder can move)."""
    for name in _TLS_FILES:
        value = json.loads(config.get_json(f"transport/link/tls/{name}"))
        if not value:
            continue
        path = value if os.path.isabs(value) else os.path.normpath(os.path.join(folder, value))
        if not os.path.isfile(path):
            raise HoexpError(f"{config_file}: transport/link/tls/{name} names {path}, which does not exist")
        config.insert_json5(f"transport/link/tls/{name}", json.dumps(path))


def open_session(
    endpoint: str | None = None, config_file: str | None = None, *, mode: str | None = None, wait_s: float | None = None
):
    """Open a zenoh session for a hoexp process (loopback-only unless a config file says otherwise).

    `mode` (default: ``$HOEXP_ZENOH_MODE``, else ``auto``) is one of :data:`MODES`, see the module's
    text; `wait_s` is how long a ``client`` waits for the router (default :data:`CLIENT_WAIT_S`;
    ``auto`` only looks once). A config file overrides both."""
    import zenoh

    config_file = config_file or os.environ.get("HOEXP_ZENOH_CONFIG")
    if config_file:
        try:
            config = zenoh.Config.from_file(config_file)
        except Exception as exc:
            raise HoexpError(f"{config_file}: not a valid zenoh config ({exc})") from None
        _resolve_tls_paths(config, os.path.dirname(os.path.abspath(config_file)), config_file)
        try:
            return zenoh.open(config)
        except Exception as exc:  # zenoh raises its own ZError for files and connections alike
            raise HoexpError(
                f"{config_file}: cannot open zenoh with this config; if it names a router, is the "
                f"router running and reachable, and does it accept this certificate? ({exc})"
            ) from None
    endpoint = endpoint or endpoint_default()
    if not endpoint.startswith(("tcp/127.", "tcp/localhost:", "tcp/[::1]:")):
        raise HoexpError(
            f"zenoh endpoint {endpoint!r} is not on loopback; to reach other machines use a "
            "zenoh config file (--zenoh-config) that also sets access control (docs/security.md)"
        )
    mode = mode or os.environ.get(MODE_ENV) or "auto"
    if mode not in MODES:
        raise HoexpError(f"{MODE_ENV}={mode!r}: allowed {', '.join(MODES)}")
    if mode == "router":
        try:
            return zenoh.open(_config("router", [endpoint], []))
        except Exception as exc:
            raise HoexpError(
                f"cannot listen on {endpoint}: another process holds it (a router of this station runs "
                f"already?) ({_short(exc)})"
            ) from None
    wait = (CLIENT_WAIT_S if wait_s is None else wait_s) if mode == "client" else 0.0
    try:
        return zenoh.open(_config("client", [], [endpoint], wait))
    except Exception as exc:
        if mode == "client":
            raise HoexpError(
                f"no router of the station on {endpoint} within {wait:g} s (start `hoexp router "
                f"--endpoint {endpoint}`, or the console, which starts it) ({_short(exc)})"
            ) from None
    try:  # auto, nothing listens: this process is the router (a station of commands started by hand)
        return zenoh.open(_config("router", [endpoint], []))
    except Exception:
        pass  # another process became the router meanwhile: connect to it
    try:
        return zenoh.open(_config("client", [], [endpoint], CLIENT_WAIT_S))
    except Exception as exc:
        raise HoexpError(f"cannot open a zenoh session on {endpoint} ({_short(exc)})") from None


def _short(exc: BaseException) -> str:
    """Zenoh's error text without its source location."""
    return str(exc).split(" at /")[0].strip()


def connected_routers(session) -> int:
    """How many routers a client session is connected to now (0: it lost its station)."""
    try:
        return len(list(session.info.routers_zid()))
    except Exception:  # noqa: BLE001 - a closed session
        return 0


def key_suffix(key_expr) -> str:
    """``motion/setpoint`` of ``hoexp/<station>/motion/setpoint`` (the key in :data:`hoexp.interfaces.INTERFACES`)."""
    parts = str(key_expr).split("/", 2)
    if len(parts) < 3 or parts[0] != "hoexp":
        raise ValueError(f"{key_expr!r} is not a station key (hoexp/<station>/...)")
    return parts[2]


@functools.cache
def _encoding(text: str):
    import zenoh

    return zenoh.Encoding(text)


def encoding_for(key_expr):
    """The zenoh encoding of a station key, from :data:`hoexp.interfaces.INTERFACES` (KeyError if not there)."""
    return _encoding(encoding_text(key_suffix(key_expr)))


def congestion_for(key_expr):
    """The zenoh congestion control of a station key: its :attr:`~hoexp.interfaces.Interface.delivery`
    in :data:`hoexp.interfaces.INTERFACES` (``drop`` -> ``DROP``, ``block`` -> ``BLOCK``).

    Raises
    ------
    ValueError
        For a key that is not put (a liveliness token has no delivery).
    """
    import zenoh

    delivery = INTERFACES[key_suffix(key_expr)].delivery
    if delivery not in DELIVERIES:
        raise ValueError(f"{key_expr}: not a put key (delivery {delivery!r}; a put has one of {DELIVERIES})")
    return zenoh.CongestionControl.BLOCK if delivery == "block" else zenoh.CongestionControl.DROP


def declare_publisher(session, key_expr: str, **options):
    """A publisher on a station key, declared with the key's encoding (every put of it carries it)
    and congestion control (:func:`congestion_for`)."""
    return session.declare_publisher(
        key_expr, encoding=encoding_for(key_expr), congestion_control=congestion_for(key_expr), **options
    )


def encoding_problem(sample, key_expr=None) -> str | None:
    """None if `sample` carries its key's encoding, or its type without a schema, or none at all
    (``zenoh/bytes``: a put that sets no encoding); otherwise what is wrong, in words. Another
    schema (e.g. a newer major ``.../2``) is refused. `key_expr` defaults to the sample's key."""
    expected = encoding_for(sample.key_expr if key_expr is None else key_expr)
    got = sample.encoding
    if got == expected:
        return None
    mime, _, schema = str(got).partition(";")
    if not schema and mime in ("zenoh/bytes", str(expected).partition(";")[0]):
        return None
    return f"encoding {got} (expected {expected})"


def _finite(value):
    """JSON has no NaN or infinity: they become null (recursively)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_bytes(data: dict) -> bytes:
    """The UTF-8 JSON of a message: sorted keys, non-finite numbers as null (strict JSON)."""
    return json.dumps(_finite(data), sort_keys=True, allow_nan=False).encode()


def publish_json(session, key_expr: str, data: dict) -> None:
    """Put a JSON message on a station key, with the key's encoding (``application/json;<schema>``)
    and congestion control (:func:`congestion_for`: an announcement, a screen, a summary or an
    error waits for room on a congested link instead of being dropped)."""
    session.put(
        key_expr, json_bytes(data), encoding=encoding_for(key_expr), congestion_control=congestion_for(key_expr)
    )


MAX_JSON_BYTES = 64 * 1024
"""Largest JSON message accepted from the network (announcements, status, summaries)."""


def decode_json(sample, max_bytes: int = MAX_JSON_BYTES) -> dict:
    """A JSON *object* from a zenoh sample; ValueError (saying why) for anything else.

    Untrusted input: the payload is bounded to `max_bytes`, must carry the key's encoding (or
    none) and must decode to a JSON object.
    """
    problem = encoding_problem(sample)
    if problem is not None:
        raise ValueError(problem)
    raw = sample.payload.to_bytes()
    if len(raw) > max_bytes:
        raise ValueError(f"message of {len(raw):,} bytes is larger than the {max_bytes:,} allowed")
    try:
        value = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not UTF-8 JSON ({exc})") from None
    if not isinstance(value, dict):
        raise ValueError(f"expected a JSON object, got {type(value).__name__}")
    return value
