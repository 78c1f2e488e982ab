"""The Kinova backend's timing through the C stand-in of Kinova's command layer, on the wall clock.

Builds tests/kinova_stub/kinovastub.c with the system's compiler, drives ``KinovaMico`` with
a 20 Hz target loop (the twin's control rate) and prints one JSON object:

* ``points_per_s_*``: velocity points the stub took in each whole second (min, max);
* ``point_interval_*_ms``: time between two points as the stub received them (p50, p99, max);
* ``command_to_state_*_ms``: from ``send_targets`` of a small step, with the arm at rest,
  to the first ``read_state`` that shows the joint moving (median, p95, max).

    PYTHONPATH=$PWD python scripts/kinova_stub_timing.py --seconds 20 --steps 40
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import kinova_stub  # noqa: E402
from robots.mico.kinova import KinovaArmConfig, KinovaMico  # noqa: E402
from robots.mico.kinova.bench import sweep  # noqa: E402


def latency(arm: KinovaMico, steps: int) -> list[float]:
    """Command-to-state latencies [s] of ``steps`` small steps of joint 6 from rest."""
    out = []
    for _ in range(steps):
        time.sleep(0.2)  # at rest
        q0 = arm.read_state().position
        sent = time.monotonic()
        arm.send_targets(q0 + np.r_[np.zeros(5), np.deg2rad(0.5)])
        while abs(arm.read_state().position[5] - q0[5]) < np.deg2rad(0.001):
            time.sleep(0.0002)
        out.append(time.monotonic() - sent)
        arm.send_targets(arm.read_state().position)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="streaming time [s]")
    parser.add_argument("--steps", type=int, default=40, help="latency steps")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = kinova_stub.build(Path(folder))
        stub = kinova_stub.Stub(path)
        with KinovaMico(KinovaArmConfig(path, control_dt=0.05)) as arm:
            sweep(arm, args.seconds)
            times = stub.point_times()
            lat = np.array(latency(arm, args.steps)) * 1e3
    times = times[times >= times[0] + 0.5]
    per_second = np.histogram(times, bins=np.arange(times[0], times[-1], 1.0))[0]
    intervals = np.diff(times) * 1e3
    print(json.dumps({
        "seconds": args.seconds,
        "points_per_s_min": int(per_second.min()),
        "points_per_s_max": int(per_second.max()),
        "point_interval_p50_ms": round(float(np.percentile(intervals, 50)), 3),
        "point_interval_p99_ms": round(float(np.percentile(intervals, 99)), 3),
        "point_interval_max_ms": round(float(intervals.max()), 3),
        "command_to_state_median_ms": round(float(np.median(lat)), 2),
        "command_to_state_p95_ms": round(float(np.percentile(lat, 95)), 2),
        "command_to_state_max_ms": round(float(lat.max()), 2),
        "latency_steps": args.steps,
    }))


if __name__ == "__main__":
    main()
