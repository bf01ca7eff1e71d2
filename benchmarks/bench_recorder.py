"""The recorder's cost per tick: RunWriter against the per-message path it replaced (issue 24).

Usage, on one core::

    taskset -c 1 .venv/bin/python benchmarks/bench_recorder.py [--plan roggenkamper2016_yaw]
        [--condition C3] [--repeat 7]

Records one realistic run (the simulated pilot's fast-clock run of ``--plan``/``--condition``,
~9,000 ticks, read back from its file) ``--repeat`` times with each writer, alternating, in one
process:

``RunWriter``
    today's writer: ticks packed into a buffer, encoded per chunk (:mod:`hoexp.recording._tickbatch`).
``per-message``
    the former path, kept here as the reference: protobuf's ``SerializeToString`` of every tick
    and one ``mcap`` ``Writer.add_message`` each.

Both write the run as an experiment does (``run_start``, the ticks with a flush every second of
run time, ``run_end`` with its flush, close with footer and fsync); the time per tick counts
all of it. Prints min and median per tick (µs) and the ratio of the medians, and checks that
the two files are equal byte for byte (same wall clock given to both).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bench_mcap_layout import realistic_samples  # noqa: E402 - the module beside this one

import hoexp.recording.writer as writer_module  # noqa: E402
from hoexp.recording.schema import TickSampleMsg  # noqa: E402
from hoexp.recording.writer import RunWriter  # noqa: E402
from hoexp.sim.signals import TICK_FIELDS, TickSample  # noqa: E402


class PerMessageWriter(RunWriter):
    """RunWriter with the per-message tick path it had before (protobuf + add_message per tick).

    Also the reference of ``tests/integration/test_recording_bulk.py``: RunWriter's files equal its files.
    """

    def write_tick(self, sample: TickSample) -> None:
        if self.failure is not None:
            raise self.failure
        t = sample[1]
        ns = self.start_time_ns + round(t * 1e9)
        data = TickSampleMsg(**dict(zip(TICK_FIELDS, sample))).SerializeToString()
        try:
            self._add(self._tick_cid, ns, data, ns, self.ticks_written & 0xFFFFFFFF)
        except OSError as err:
            raise self._failed(err) from None
        self.ticks_written += 1
        self.last_t = t
        if t >= self._next_flush_t:
            self._flush_now()
            self._next_flush_t = t + self.flush_interval_s


def record(cls, path: Path, samples: list[TickSample]) -> float:
    """Seconds to record ``samples`` as a run, open to close."""
    start = time.perf_counter()
    rec = cls(path, {"run_id": "bench", "seed": 1}, tick_rate_hz=100.0)
    rec.write_event(0.0, "run_start", planned_ticks=len(samples))
    write_tick = rec.write_tick
    for sample in samples:
        write_tick(sample)
    rec.write_event(samples[-1].t, "run_end", status="completed", ticks=len(samples))
    rec.close()
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="roggenkamper2016_yaw")
    ap.add_argument("--condition", default="C3")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

    samples = realistic_samples(args.plan, args.condition)
    clock = time.time_ns()
    writer_module.time.time_ns = lambda: clock  # the same start time for both files
    per_tick: dict[str, list[float]] = {"RunWriter": [], "per-message": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat + 1):  # the first round warms up and is not counted
            for name, cls in (("RunWriter", RunWriter), ("per-message", PerMessageWriter)):
                path = Path(tmp) / f"{name}-{i}.mcap"
                seconds = record(cls, path, samples)
                if i:
                    per_tick[name].append(seconds / len(samples) * 1e6)
            same = (Path(tmp) / f"RunWriter-{i}.mcap").read_bytes() == (
                Path(tmp) / f"per-message-{i}.mcap"
            ).read_bytes()
            if not same:
                raise SystemExit("the two writers wrote different files")
            for name in per_tick:
                (Path(tmp) / f"{name}-{i}.mcap").unlink()
    print(f"{len(samples)} ticks of {args.plan} {args.condition}, {args.repeat} rounds; files equal byte for byte")
    for name, values in per_tick.items():
        print(f"{name:12s} min {min(values):6.2f} us/tick  median {statistics.median(values):6.2f} us/tick")
    ratio = statistics.median(per_tick["per-message"]) / statistics.median(per_tick["RunWriter"])
    print(f"per-message / RunWriter (medians): {ratio:.1f}x")


if __name__ == "__main__":
    main()
