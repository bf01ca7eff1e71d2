"""Read the newest aborted run under a recordings folder: when the stop came, where the ramp began.

    python check.py RECORDINGS_DIR LABEL

Prints one line: the path that stopped it, the tick the request came in, the first ramp tick,
the ramp's length in ticks, whether the recorded setpoint follows the raised-cosine ramp from
the last setpoint to 0, the platform's reported yaw at the ramp's end, and run_end's reason.
"""

import sys
from pathlib import Path

import numpy as np

from hoexp.recording import read_run
from hoexp.sim.platform import neutral_ramp

root, label = Path(sys.argv[1]), sys.argv[2]
runs = sorted(root.rglob("*.mcap"), key=lambda p: p.stat().st_mtime)
run = read_run(runs[-1])
ev = {e["kind"]: e for e in run.events}
req, end = ev.get("stop_requested"), ev["run_end"]
if req is None:
    print(f"{label:10s} {runs[-1].name}: no stop_requested event; run_end {end['status']} ({end.get('reason')})")
    sys.exit(1)
k, sp = req["k"], run.signals["setpoint_yaw"]
dt = float(np.median(np.diff(run.signals["t"])))
n = ev["stopped"]["ramp_ticks"]
expected = np.array([neutral_ramp(sp[k - 1], i, n, dt)[0] for i in range(1, n + 1)])
follows = bool(np.allclose(sp[k : k + n], expected, rtol=0, atol=1e-9))
yaw = run.signals.get("platform_yaw")
last = f"{yaw[-1]:+.4f}" if yaw is not None else "?"
print(
    f"{label:10s} {runs[-1].parent.name}/{runs[-1].name}: {req['what']!r} in tick {req['requested_in_tick']}, "
    f"ramp from tick {k} ({k - req['requested_in_tick']} tick after), {n} ticks, follows the ramp: {follows}, "
    f"from {sp[k - 1]:+.3f} deg, platform yaw at the end {last} deg; run_end {end['status']}: {end.get('reason')!r}"
)
