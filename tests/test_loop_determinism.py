"""The control loop's numbers are pinned to the bit: a speed-up may not move a single one.

The study's results (docs/results) are reproduced to the digit from their seeds, so every
change to the loop (mink IK, the human, the task's observation and reward, the arm's
clipping) must leave each physics state, command and observation bit-identical. These
digests were recorded from main before the loop-overhead work (docs/speed.md); if one fails,
the change altered the twin's behaviour (a reordered floating-point sum is enough), not
just its speed. The digests hold on this project's machine and CI (same wheels, same CPU
family); a BLAS or MuJoCo of another build may round differently.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import twin
from twin.policies import random_policy

STEPS = 200
DIGESTS = {
    "walled": "017237b19f85c1eb0f842f249a3510fcaac784294f5f7857bddaaa1de9eed00e",
    "open": "4a23486bbd1427ce8869f0f3d5938f3ba22c12b1d5ffa13c00a36960828a19a3",
}


def loop_digest(board: str, steps: int = STEPS) -> str:
    """sha256 of every state, command, hand pose, observation and reward of a random run."""
    env = twin.load(board, seed=0)
    policy = random_policy(0)
    d = env.physics.data.ptr
    digest = hashlib.sha256()
    ts = env.reset()
    for _ in range(steps):
        ts = env.step(policy(ts.observation))
        digest.update(env.physics.get_state().tobytes())
        for array in (d.ctrl, d.mocap_pos, d.mocap_quat, *ts.observation.values()):
            digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        digest.update(np.float64(ts.reward).tobytes())
        if ts.last():
            ts = env.reset()
    return digest.hexdigest()


@pytest.mark.parametrize("board", sorted(DIGESTS))
def test_the_loop_reproduces_the_recorded_trajectory_to_the_bit(board):
    assert loop_digest(board) == DIGESTS[board]
