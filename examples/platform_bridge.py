"""A minimal motion-platform bridge for a hoexp station: zenoh and struct only, no hoexp code.

It does what docs/interfaces.md asks of a platform: holds the liveliness token, applies one run's
setpoints (in sequence, finite, inside the limits) after the platform delay, echoes token and tick
in a state every 10 ms, hands back on tick -1 or 0.5 s of silence and then ramps to neutral.
Put your motion base in `move()`. Usage: python platform_bridge.py --connect tcp/127.0.0.1:7447,
or on a lab network python platform_bridge.py --zenoh-config lab/platform.json5 (the certificate
paths in a config are relative to the config file, as for hoexp's own commands).
"""

import argparse
import json
import math
import os
import signal
import struct
import sys
import threading
import time

import zenoh

MOTION = struct.Struct("<16sq4d")  # token, tick k, t s, yaw deg, rate deg/s, acc deg/s^2: 56 bytes
ENCODING = "application/octet-stream;hoexp.Motion/1"
ACCEPTED = {ENCODING, "application/octet-stream", "zenoh/bytes"}  # docs/interfaces.md "Encodings on receipt"
PERIOD_S, RELEASE_S, RAMP_S = 0.010, 0.5, 1.0
YAW_LIMIT, RATE_LIMIT, ACC_LIMIT = 30.0, 60.0, 500.0  # deg, deg/s, deg/s^2: the plan's limits (hoexp's defaults)


TLS_FILES = ("root_ca_certificate", "listen_private_key", "listen_certificate", "connect_private_key",
             "connect_certificate")  # fmt: skip


def fail(text):
    """End with one line on stderr (exit 1), never a traceback."""
    sys.exit(f"platform_bridge: {' '.join(str(text).split())}")


def load_config(path):
    """The zenoh config in `path`, its relative certificate paths resolved against the file's folder."""
    try:
        conf = zenoh.Config.from_file(path)
    except Exception as exc:  # zenoh raises its own ZError for a missing file and bad JSON5 alike
        fail(f"{path}: not a readable zenoh config ({exc})")
    folder = os.path.dirname(os.path.abspath(path))
    for name in TLS_FILES:
        value = json.loads(conf.get_json(f"transport/link/tls/{name}"))
        if not value:
            continue
        full = value if os.path.isabs(value) else os.path.normpath(os.path.join(folder, value))
        if not os.path.isfile(full):
            fail(f"{path}: transport/link/tls/{name} names {full}, which does not exist")
        conf.insert_json5(f"transport/link/tls/{name}", json.dumps(full))
    return conf


def move(yaw, rate, acc):
    """Command the motion base; return the state it reports (here: exactly the setpoint).

    A real base's controller must move no faster than its rate and acceleration limits allow; if it
    reports measured positions, set the plan's ``platform.actuator`` (docs/interfaces.md, item 6)."""
    return yaw, rate, acc


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    ap.add_argument("--zenoh-config", help="a zenoh config file instead (lab network: hoexp lab-config)")
    ap.add_argument("--station", default="lab")
    ap.add_argument("--yaw-limit", type=float, default=YAW_LIMIT)
    ap.add_argument("--rate-limit", type=float, default=RATE_LIMIT)
    ap.add_argument("--acc-limit", type=float, default=ACC_LIMIT)
    ap.add_argument(
        "--delay-ms",
        type=float,
        default=30.0,
        help="delay added before applying a setpoint: 30 for this desktop stand-in (SIMONA's motion path); "
        "0 for real hardware, whose own latency is the delay (measure it, put it in platform.delay_s)",
    )
    args = ap.parse_args()
    if args.zenoh_config:
        conf = load_config(args.zenoh_config)
    else:
        conf = zenoh.Config()
        for path, value in [
            ("mode", "client"),
            ("connect/endpoints", [args.connect]),
            ("scouting/multicast/enabled", False),
            ("scouting/gossip/enabled", False),
        ]:
            conf.insert_json5(path, json.dumps(value))
    try:
        z = zenoh.open(conf)
    except Exception as exc:
        where = args.zenoh_config or args.connect
        fail(
            f"{where}: cannot open zenoh; is the router running and reachable, and does it accept this certificate? ({exc})"
        )
    base = f"hoexp/{args.station}"
    pub = z.declare_publisher(f"{base}/platform/state", encoding=ENCODING)
    delay_s = args.delay_ms / 1e3
    lock, pending, owner, rejected = threading.Lock(), [], {"token": None, "k": -1, "seen": -1e9}, {}

    def reject(reason, k):
        n = rejected[reason] = rejected.get(reason, 0) + 1
        if n <= 10 or n % 100 == 0:
            z.put(
                f"{base}/platform/rejected",
                json.dumps({"reason": reason, "k": k, "count": n}),
                encoding="application/json;hoexp.PlatformRejected/1",
            )

    def on_setpoint(sample):
        now, raw = time.monotonic(), sample.payload.to_bytes()
        if str(sample.encoding) not in ACCEPTED:
            return reject(f"setpoint with encoding {sample.encoding} (expected {ENCODING})", None)
        if len(raw) != MOTION.size:
            return reject(f"setpoint of {len(raw)} bytes (expected {MOTION.size})", None)
        token, k, t, yaw, rate, acc = MOTION.unpack(raw)
        with lock:
            owned = owner["token"] is not None and now - owner["seen"] < RELEASE_S
            if k == -1:  # the run hands the platform back
                if token == owner["token"]:
                    owner.update(token=None, k=-1)
                return None
            if owned and token != owner["token"]:
                return reject("setpoint of another run while a run owns the platform", k)
            if (
                not all(map(math.isfinite, (yaw, rate, acc)))
                or abs(yaw) > args.yaw_limit
                or abs(rate) > args.rate_limit
                or abs(acc) > args.acc_limit
            ):
                return reject("setpoint not finite or outside the platform's travel", k)
            if owned and k <= owner["k"]:
                return reject("setpoint out of sequence (repeated or older tick)", k)
            owner.update(token=token, k=k, seen=now)
            pending.append((now + delay_s, token, k, t, yaw, rate, acc))
        return None

    sub = z.declare_subscriber(f"{base}/motion/setpoint", on_setpoint)
    alive = z.liveliness().declare_token(f"{base}/platform/alive")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    token, k, state, ramp, last = bytes(16), -1, (0.0, 0.0, 0.0), None, time.monotonic()
    print(f"bridge ready: station {args.station}", flush=True)
    while not stop.is_set():
        with lock:
            due = pending[0][0] if pending else last + PERIOD_S
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
            continue
        with lock:
            item = pending.pop(0) if pending and pending[0][0] <= time.monotonic() else None
            silent = owner["token"] is None or time.monotonic() - owner["seen"] >= RELEASE_S
        if item:  # apply the setpoint its delay after it arrived
            _, token, k, t, *setpoint = item
            state, ramp = move(*setpoint), None
        else:  # heartbeat: the last state again, t NaN; a silent run is ramped to neutral (raised cosine)
            t = math.nan
            if silent and (ramp or any(state)):
                y0, i = ramp or (state[0], 0)
                i, w = i + 1, math.pi / RAMP_S
                s = min(i * PERIOD_S / RAMP_S, 1.0)
                state = move(y0 * 0.5 * (1 + math.cos(math.pi * s)), -y0 * 0.5 * w * math.sin(math.pi * s), 0.0)
                ramp = (y0, i) if s < 1.0 else None
        pub.put(MOTION.pack(token, k, t, *state))
        last = time.monotonic()
    for handle in (alive, sub, pub):
        handle.undeclare()
    z.close()


if __name__ == "__main__":
    main()
