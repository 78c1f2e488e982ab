"""The control loop follows a recorded trajectory: a speed-up may not change what the twin does.

Every state, command, hand pose, observation and reward of a random-policy run is compared with
a trajectory recorded from main (tests/data/loop_trajectory.npz) over its first
``PINNED_STEPS`` steps, where the dynamics are not yet chaotic. There the trajectories of
every OpenBLAS kernel measured agree within 2e-10 relative (docs/reproducibility.md): NumPy's
matrix products in the per-step IK sum in a kernel-dependent order. Later, a wall contact amplifies that rounding to
whole millimetres, so no test compares those steps with a recording; within one process the
same seed still repeats to the bit. A changed gain, sign, ordering of the loop's parts or
seed moves a pinned value by far more than the tolerance.

To record again (only when the twin's behaviour is meant to change):
``python tests/test_loop_determinism.py`` writes the file anew.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import twin
from twin.policies import random_policy

RECORDING = Path(__file__).parent / "data" / "loop_trajectory.npz"
BOARDS = ("walled", "open")
PINNED_STEPS = 40
REPEAT_STEPS = 200
RTOL = 1e-9  # 5x the largest spread over the kernels measured
ATOL = 1e-12  # for values that are zero up to rounding (a board angle at rest)


def loop_trajectory(board: str, steps: int) -> np.ndarray:
    """One row per control step: state, ctrl, mocap pose, observation and reward (float64)."""
    env = twin.load(board, seed=0)
    policy = random_policy(0)
    d = env.physics.data.ptr
    rows = []
    ts = env.reset()
    for _ in range(steps):
        ts = env.step(policy(ts.observation))
        parts = (env.physics.get_state(), d.ctrl, d.mocap_pos, d.mocap_quat, *ts.observation.values(), ts.reward)
        rows.append(np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts]))
        if ts.last():
            ts = env.reset()
    return np.array(rows)


@pytest.mark.parametrize("board", BOARDS)
def test_the_loop_follows_the_recorded_trajectory_while_it_is_not_chaotic(board):
    recorded = np.load(RECORDING)[board]
    assert recorded.shape[0] == PINNED_STEPS
    np.testing.assert_allclose(loop_trajectory(board, PINNED_STEPS), recorded, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("board", BOARDS)
def test_a_seed_repeats_the_whole_run_to_the_bit_within_one_process(board):
    assert np.array_equal(loop_trajectory(board, REPEAT_STEPS), loop_trajectory(board, REPEAT_STEPS))


if __name__ == "__main__":
    np.savez_compressed(RECORDING, **{board: loop_trajectory(board, PINNED_STEPS) for board in BOARDS})
    print(f"wrote {RECORDING}")
