"""Speed figures of the Kinova stream: the gaps between its velocity points, against the
project's C stand-in of Kinova's command layer (tests/kinova_stub), on the wall clock."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from robots.mico.errors import MicoError
from robots.mico.kinova.arm import KinovaMico
from robots.mico.kinova.config import KinovaArmConfig

# The stand-in's folder in a checkout (the bench builds it with the system's compiler).
STUB_FOLDER = Path(__file__).resolve().parents[3] / "tests" / "kinova_stub"
# A busy process of the loaded figure, at normal priority (the load: two of these).
_BUSY = [sys.executable, "-c", "while True: pass"]
# The first points after connect are the stream settling in; they are left out [s].
SETTLE = 0.5


def _stub_module():
    """tests/kinova_stub, imported by its path (it is not part of the installed package)."""
    init = STUB_FOLDER / "__init__.py"
    if not init.is_file():
        raise MicoError(f"the Kinova figures need the project's stand-in {STUB_FOLDER}: run them from a checkout.")
    spec = importlib.util.spec_from_file_location("kinova_stub", init)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    if module.compiler() is None:
        raise MicoError("the Kinova figures build the stand-in tests/kinova_stub/kinovastub.c: no C compiler (cc) on PATH.")
    return module


def sweep(arm: KinovaMico, seconds: float, control_dt: float = 0.05) -> None:
    """A target loop at the twin's control rate that sweeps joint 1 back and forth."""
    q0 = arm.read_state().position
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < seconds:
        arm.read_state()
        arm.send_targets(q0 + np.r_[0.3 * np.sin(0.5 * k * control_dt), np.zeros(5)])
        k += 1
        time.sleep(max(0.0, start + k * control_dt - time.monotonic()))


def stream_gaps_ms(seconds: float, busy: int = 0) -> np.ndarray:
    """Time between two velocity points as the stand-in received them [ms], while a 20 Hz
    target loop runs for ``seconds`` [s] beside ``busy`` busy processes (each in a session
    of its own, as from a terminal of its own)."""
    stub_module = _stub_module()
    load = [subprocess.Popen(_BUSY, start_new_session=True) for _ in range(busy)]
    try:
        with tempfile.TemporaryDirectory() as folder:
            path = stub_module.build(Path(folder))
            stub = stub_module.Stub(path)
            stub.reset()
            with KinovaMico(KinovaArmConfig(path, control_dt=0.05)) as arm:
                sweep(arm, seconds)
            times = stub.point_times()
    finally:
        for process in load:
            process.kill()
            process.wait()
    times = times[times >= times[0] + SETTLE]
    return np.diff(times) * 1e3


def bench_kinova(seconds: float = 10.0) -> dict[str, float]:
    """The Kinova stream's gaps between points [ms] (10 ms due): p99 idle, and the longest
    beside two busy processes at normal priority."""
    idle = stream_gaps_ms(seconds, busy=0)
    loaded = stream_gaps_ms(seconds, busy=2)
    return {
        "kinova_stream_gap_p99_ms": float(np.percentile(idle, 99)),
        "kinova_stream_gap_p99_ms_loaded": float(np.percentile(loaded, 99)),
        "kinova_stream_gap_max_ms_loaded": float(loaded.max()),
    }
