"""The hardware run, end to end on python-can's virtual bus with the arm emulated."""

from __future__ import annotations

import subprocess
import sys
import uuid

import numpy as np
import pytest

import twin
from cli.main import main
from control.human import ScriptedHuman
from twin.hardware.episode import Mirror
from twin.recording import read_episode


def test_the_mirror_predicts_an_identical_twin_to_within_millimetres():
    human = ScriptedHuman(lambda t: np.array([0.5 * np.sin(1.5 * t), 0.4 * np.cos(t)]))
    world = twin.load("walled", seed=0, human=human)
    world.reset()
    mirror = Mirror(twin.load("walled", seed=0))
    mirror.reset(world.physics.joint_positions())
    dt = world.control_timestep()
    ball_gaps = []
    for step in range(60):
        gap = mirror.update(
            world.physics.joint_positions(),
            world.physics.joint_velocities(),
            world.physics.ball_in_board()[0][:2],
            dt,
        )
        if step > 5:
            ball_gaps.append(gap.ball)
        q = mirror.task.command_robot(twin.policies.level_command(mirror.observation))
        mirror.predict(q)
        world.task.command_human(world.physics)
        world.physics.data.ptr.ctrl[world.physics.arm_ctrl] = q
        world.physics.step(25)
        world.task.after_step(world.physics)
    assert np.median(ball_gaps) < 0.003
    # The mirror infers the board's pose from the arm's grip; the world's grip weld gives
    # a little under the human's pull, which the mirror does not see (a known gap).
    np.testing.assert_allclose(
        mirror.observation["board_angles"], world.physics.board_angles(), atol=np.deg2rad(2.5)
    )


@pytest.mark.timeout(180)
def test_twin_run_on_can_with_the_emulated_arm_and_the_rendered_camera_completes_an_episode(tmp_path):
    channel = f"twin-e2e-{uuid.uuid4().hex[:8]}"
    argv = [
        sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "virtual",
        "--can-channel", channel, "--emulate-arm", "--camera", "sim", "--board", "walled",
        "--human", "sine", "--steps", "80", "--record", str(tmp_path),
    ]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr[-2000:]
    line = out.stdout.strip().splitlines()[-1]
    assert "80 steps" in line and "twin-vs-measured gap" in line
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert episode.meta["backend"] == "can" and episode.meta["steps_run"] == 80
    seen = episode["ball_seen"] > 0
    assert seen.mean() > 0.2
    gaps = episode["ball_gap"][np.isfinite(episode["ball_gap"])]
    assert gaps.size > 5 and np.median(gaps) < 0.02
    # The arm really moved as commanded: measured joints follow the targets.
    assert np.max(np.abs(episode["joint_positions"][-1] - episode["joint_targets"][-1])) < np.deg2rad(5)


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "--backend can needs --can-interface, --can-channel, --camera"),
        (["--can-interface", "virtual", "--can-channel", "x", "--camera", "sim"], "--camera sim renders the stand-in"),
        (["--can-interface", "virtual", "--can-channel", "x", "--camera", "0"], "needs --calibration FILE"),
    ],
)
def test_incomplete_hardware_arguments_end_with_one_clear_line(extra, message, capsys):
    assert main(["run", "--backend", "can", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
