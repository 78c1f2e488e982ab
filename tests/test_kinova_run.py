"""`twin run --backend kinova`: an episode on the C stand-in of Kinova's command layer, the
twin mirroring the stand-in's joints, the ball from a video of the rendered board."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import twin
from cli.main import main
from robots.mico.kinova import units
from twin.camera.sources import SimCamera
from twin.recording import read_episode

sys.path.insert(0, str(Path(__file__).parent))
import kinova_stub  # noqa: E402

STEPS = 20


@pytest.fixture(scope="module")
def board_video(tmp_path_factory) -> tuple[Path, Path, np.ndarray]:
    """(video, calibration, the twin's grip pose [rad]): the open board rendered from the
    overhead camera with the ball at its start, as a camera over the real board would see it."""
    folder = tmp_path_factory.mktemp("camera")
    env = twin.load("open", seed=0)
    env.reset()
    camera = SimCamera(env.physics)
    try:
        video = folder / "board.avi"
        frame = camera.read()
        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, frame.shape[1::-1])
        for _ in range(2 * STEPS):
            writer.write(frame)
        writer.release()
        calibration = camera.calibration().save(folder / "calibration.json")
    finally:
        camera.close()
    return video, calibration, env.physics.joint_positions().copy()


@pytest.fixture
def arm_at_grip(stub_path, board_video, monkeypatch, tmp_path) -> kinova_stub.StubFiles:
    """The stand-in arm (in the run's stream process) holding the twin's grip pose at power-on,
    writing its points and calls to files; every "place the ball, then press Enter" of the
    run is answered."""
    files = kinova_stub.StubFiles(tmp_path)
    for name, value in files.env(units.angles_to_kinova(board_video[2])).items():
        monkeypatch.setenv(name, value)
    monkeypatch.setattr(sys, "stdin", io.StringIO("\n" * 8))  # the person places each ball
    return files


def handed_back(files: kinova_stub.StubFiles) -> bool:
    """Control handed back in kinova-ros's order: trajectories erased, then released, closed."""
    tail = [c for c in files.calls() if c in ("EraseAllTrajectories", "StopControlAPI", "CloseAPI")][-3:]
    return tail == ["EraseAllTrajectories", "StopControlAPI", "CloseAPI"] and files.calls()[-1] == "CloseAPI"


def on_kinova(command: str, stub_path: Path, board_video, *options: str) -> list[str]:
    """``twin COMMAND`` on the stand-in SDK, the ball from the board's video."""
    video, calibration, _ = board_video
    return [
        command, "--backend", "kinova", "--kinova-lib", str(stub_path), "--camera", str(video),
        "--calibration", str(calibration), "--board", "open", *options,
    ]


@pytest.mark.slow
def test_an_episode_on_kinovas_sdk_mirrors_the_arms_joints_and_hands_control_back(
    stub_path, board_video, arm_at_grip, tmp_path, capsys
):
    grip, stub, out = board_video[2], arm_at_grip, tmp_path / "rec"
    code = main(on_kinova("run", stub_path, board_video, "--robot", "level", "--episodes", "1",
                          "--steps", str(STEPS), "--record", str(out)))
    assert code == 0, capsys.readouterr().err
    episode = read_episode(sorted(out.glob("*.npz"))[0])
    recorded = episode["joint_positions"]
    assert len(recorded) == STEPS
    # The twin mirrored what the SDK reported: the first row is the stand-in's pose.
    np.testing.assert_allclose(recorded[0], grip, atol=np.deg2rad(0.05))
    np.testing.assert_allclose(recorded[-1], units.angles_from_kinova(stub.final_angles()), atol=np.deg2rad(2.0))
    # What the SDK reports beside the angles is recorded each step: torques and currents.
    assert episode.meta["backend"] == "kinova"
    # The arm's firmware and serial, as GetDevices lists them, and the command layer's version.
    assert (episode.meta["kinova_firmware"], episode.meta["kinova_serial"], episode.meta["kinova_api"]) == ("6.2.5", "PJ00000001030706", "5.2.0")
    assert episode["joint_currents"].shape == (STEPS, 6) and np.all(episode["joint_currents"] > 0)
    assert np.all(np.isfinite(episode["joint_torques"])) and np.any(episode["joint_torques"] != 0)
    assert len(stub.points()[0]) > 0  # velocity points streamed
    assert handed_back(stub)  # and nothing initialised or held when the run ended


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--emulate-arm", "--camera", "sim"], "--backend kinova drives a real MICO on USB"),
        (["--camera", "0"], "--backend kinova needs --camera (a device index or a video file) and --calibration"),
    ],
    ids=["emulated", "no-calibration"],
)
def test_kinova_arguments_that_cannot_work_are_one_line(extra, message, capsys):
    assert main(["run", "--backend", "kinova", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_a_missing_sdk_is_one_line_and_no_arm_is_driven(tmp_path, board_video, capsys):
    video, calibration, _ = board_video
    code = main([
        "run", "--backend", "kinova", "--kinova-lib", str(tmp_path / "USBCommandLayerUbuntu.so"),
        "--camera", str(video), "--calibration", str(calibration), "--steps", "5",
    ])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "does not exist" in err and "kinova-ros" in err and "udev rule" in err


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_session_on_kinovas_sdk_learns_between_its_episodes_and_hands_control_back(
    stub_path, board_video, arm_at_grip, tmp_path, capsys
):
    grip, stub, out = board_video[2], arm_at_grip, tmp_path / "session"
    code = main(on_kinova("train", stub_path, board_video, "--method", "evl", "--profile", "physical",
                          "--iterations", "1", "--steps", "8", "--out", str(out)))
    assert code == 0, capsys.readouterr().err
    from learning.study.pooling import load_sessions

    [session] = load_sessions([out / "session.json"])
    assert [row["steps"] for row in session["iterations"]] == [8] and session["validation"]["steps"] == 8
    assert len(list((out / "reward_maps").glob("map_*.npz"))) == 2  # the start and after the episode
    episode = read_episode(out / session["iterations"][0]["recording"])
    assert episode.meta["backend"] == "kinova" and episode.meta["control_timestep"] == 0.1
    # The twin mirrored the SDK's joints: the first row is the stand-in's pose.
    np.testing.assert_allclose(episode["joint_positions"][0], grip, atol=np.deg2rad(0.05))
    # Each row holds what the SDK reported beside the angles, as a run's recording does.
    for recording in (episode, read_episode(out / session["validation"]["recording"])):
        assert recording["joint_currents"].shape == recording["joint_positions"].shape and np.all(recording["joint_currents"] > 0)
        assert np.all(np.isfinite(recording["joint_torques"])) and np.any(recording["joint_torques"] != 0)
    assert len(stub.points()[0]) > 0 and handed_back(stub)  # streamed, then handed back
