"""Cost of live meshcat streaming to the control loop: ``meshcat_overhead``.

One run: the full loop (physics, mink IK, the level-holding human, a random robot
policy) for ``steps`` steps, alternately without and with a viewer
(:func:`twin.viewer.board_viewer`: the meshed arm, a reward map, both goals, the ball's
trail, the grip arrow and the heads-up line, all on) streaming to a real local
meshcat-server (no browser attached), ``repeats`` times each;
the figure is the ratio of the median loop times. The loop is pinned to one core, as
in :mod:`twin.bench.loop`; the server is a separate process.

``meshcat_thread_cpu`` is the streaming thread's own CPU time over the streamed loops'
wall time (Linux: read from ``/proc``): what the viewer takes from the loop's core,
free of the machine's load, which moves ``meshcat_overhead`` by several per cent
between runs on a busy machine.
"""

from __future__ import annotations

import os

import numpy as np

from twin.bench.loop import one_core, time_loop
from twin.policies import random_policy


RATE_SECONDS = 2.0  # [s] of loop over which the stream rate is counted


def bench_meshcat(board: str = "open", steps: int = 200, pairs: int = 9) -> dict[str, float]:
    import twin
    from twin.viewer import board_viewer

    env = twin.load(board, seed=0)
    viewer = board_viewer(env)
    viewer.set_reward_map(np.random.default_rng(0).random((64, 64)), env.task.info.ball_extent)
    viewer.set_goal(np.array([0.05, 0.0]))
    viewer.set_policy_goal(np.array([0.0, 0.05]))
    ratios = []
    try:
        with one_core():
            # The server gets the other cores: the figure is what streaming costs the
            # loop, not what a second busy process costs a machine with few cores.
            loop_core = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
            others = _all_cores() - loop_core
            if others and viewer.connection.server is not None:
                os.sched_setaffinity(viewer.connection.server.pid, others)
            # The scene's first upload (the arm's meshes) is drawing, not streaming: done first.
            time_loop(env, random_policy(0), 5, (viewer,))
            viewer.flush(timeout=30.0)
            cpu, streamed_total = 0.0, 0.0
            for r in range(pairs):
                plain = time_loop(env, random_policy(r), steps).seconds
                sent = viewer.stats.sent
                cpu0 = thread_cpu_seconds(viewer.stream.thread_id)
                streamed = time_loop(env, random_policy(r), steps, (viewer,)).seconds
                cpu += thread_cpu_seconds(viewer.stream.thread_id) - cpu0
                streamed_total += streamed
                # Each pair runs back to back, so both halves see the same machine load.
                ratios.append(streamed / plain)
            # The rate from one loop of about RATE_SECONDS: n frames a period apart span
            # n - 1 periods, and a loop of a few periods would count the last one short.
            rate_steps = max(steps, int(steps * RATE_SECONDS / plain))
            viewer.flush(timeout=30.0)
            sent = viewer.stats.sent
            streamed = time_loop(env, random_policy(pairs), rate_steps, (viewer,)).seconds
            stream_hz = (viewer.stats.sent - sent - 1) / streamed
    finally:
        viewer.close()
    figures = {
        "meshcat_overhead": float(np.median(ratios)),
        "meshcat_stream_hz": stream_hz,
    }
    if cpu == cpu:  # not NaN: /proc was there
        figures["meshcat_thread_cpu"] = cpu / streamed_total
    return figures


def thread_cpu_seconds(native_id: int | None) -> float:
    """CPU time [s] (user + system) of one thread of this process; NaN off Linux."""
    try:
        fields = open(f"/proc/self/task/{native_id}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    # utime and stime are fields 14 and 15 of stat(5); after the ")" they are the 12th and 13th.
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _all_cores() -> set[int]:
    return set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else set()
