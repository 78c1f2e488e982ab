"""Sessions of Algorithm 1 on the arm over CAN (the emulated setup) and Table I's profiles."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import twin
from cli.main import main
from learning.agent.ppo import PROFILES, ppo_profile
from learning.errors import UnknownNameError
from learning.study.pooling import load_sessions
from test_bad_input_cli import assert_one_error_line, twin_cli
from test_live_session import Page, driven_by_udp
from twin.recording import read_episode


def test_the_physical_profile_is_table_one_s_physical_column():
    physical = ppo_profile("physical")
    assert (physical.control_timestep, physical.episode_steps) == (0.1, 400)
    assert (physical.n_steps, physical.batch_size, physical.ent_coef) == (256, 128, 0.04)
    with pytest.raises(UnknownNameError, match="Valid profiles: physical, simulation"):
        ppo_profile("real")
    assert set(PROFILES) == {"simulation", "physical"}


def test_train_with_the_physical_profile_runs_the_twin_at_its_sample_time(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["train", "--board", "walled", "--method", "fixed", "--profile", "physical",
            "--iterations", "1", "--steps", "20", "--out", str(out)]
    assert main(argv) == 0
    session = json.loads((out / "session.json").read_text())
    assert session["config"]["ppo"]["control_timestep"] == 0.1 and session["config"]["ppo"]["n_steps"] == 256
    episode = read_episode(out / "recordings" / "episode_0000.npz")
    assert episode.meta["control_timestep"] == 0.1
    assert episode["t"][-1] == pytest.approx(20 * 0.1)


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_session_on_the_emulated_arm_learns_over_its_episodes_each_with_a_new_ball(tmp_path):
    out = tmp_path / "arm"
    argv = [
        sys.executable, "-m", "cli.main", "train", "--backend", "can", "--can-interface", "virtual",
        "--can-channel", "session", "--emulate-arm", "--camera", "sim", "--board", "walled",
        "--method", "evl", "--profile", "physical", "--iterations", "2", "--steps", "30", "--out", str(out),
    ]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=380)
    assert run.returncode == 0, run.stderr[-3000:]
    [session] = load_sessions([out / "session.json"])  # what twin compare reads
    assert [row["steps"] for row in session["iterations"]] == [30, 30]
    assert session["validation"]["steps"] == 30
    assert len(list((out / "reward_maps").glob("map_*.npz"))) == 3, "the reward learned after each episode"
    start = twin.load("walled").task.info.p_board_ball_start[:2]
    for row in session["iterations"]:
        episode = read_episode(out / row["recording"])
        assert episode.meta["control_timestep"] == 0.1 and episode.meta["backend"] == "can"
        # Each episode begins with a ball at rest on its start mark, a new one if the last fell.
        assert np.linalg.norm(episode["ball_position"][0] - start) < 0.02
        # The policy drove the arm: its measured joints moved during the episode.
        assert np.ptp(episode["joint_positions"], axis=0).max() > np.deg2rad(0.5)
        # Beside the mirror's series, what the arm measured: torques each row, no currents on CAN.
        assert episode["joint_torques"].shape == episode["joint_positions"].shape and np.all(np.isfinite(episode["joint_torques"]))
        assert np.all(np.isnan(episode["joint_currents"])) and episode["ball_seen"].mean() > 0.5


def test_train_on_the_arm_without_its_camera_is_one_clear_line(tmp_path, capsys):
    argv = ["train", "--backend", "can", "--can-interface", "virtual", "--can-channel", "x", "--out", str(tmp_path / "s")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--backend can needs --camera" in err[-1]


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_learning_bench_takes_the_feedback_gaps_while_ppo_learns():
    from learning.bench import bench_can_learning

    figures = bench_can_learning(seconds=1.0)
    for run in ("", "_loaded", "_normal_gateway", "_loaded_normal_gateway"):
        assert figures[f"can_learning_steps_per_s{run}"] > 0
        p99, worst = figures[f"can_feedback_gap_p99_ms_learning{run}"], figures[f"can_feedback_gap_max_ms_learning{run}"]
        assert 0 < p99 <= worst, "gaps of 10 ms state frames were taken in while PPO ran"
        # The emulated gateway's own cycles are due every 10 ms: its longest gap is at least
        # that (how much longer is the machine's load: the bench's figure, not asserted).
        assert 9 < figures[f"can_gateway_gap_max_ms_learning{run}"]
    assert figures["can_gateway_realtime"] in (0.0, 1.0)


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_person_trains_the_robot_on_the_emulated_arm_with_their_input_s_buttons_only(tmp_path):
    pattern = np.column_stack([np.linspace(-0.9, 0.9, 97), 0.5 * np.sin(np.linspace(0, 6, 97))])
    np.save(tmp_path / "pattern.npy", pattern)
    out = tmp_path / "live"
    argv = ["train", "--backend", "can", "--can-interface", "virtual", "--can-channel", "live", "--emulate-arm",
            "--camera", "sim", "--board", "walled", "--method", "evl", "--profile", "physical", "--iterations", "2",
            "--steps", "30", "--human", "udp:127.0.0.1:0", "--out", str(out)]  # fmt: skip
    code, stdout, stderr = driven_by_udp(argv, tmp_path / "pattern.npy", timeout=380)
    assert code == 0, stderr[-3000:]
    assert "2 training episodes; validation: U" in stdout
    [session] = load_sessions([out / "session.json"])  # what twin compare reads
    assert [row["steps"] for row in session["iterations"]] == [30, 30]
    assert session["validation"]["steps"] == 30
    assert session["input"] == "udp:127.0.0.1:0" and not session["discarded"]
    assert len(list((out / "reward_maps").glob("map_*.npz"))) == 3, "the reward learned after each episode"
    for row in [*session["iterations"], session["validation"]]:
        episode = read_episode(out / row["recording"])
        assert episode.meta["backend"] == "can" and episode.meta["human"] == "udp:127.0.0.1:0"
        assert episode.meta["control_timestep"] == 0.1
        # The sender's commands moved nothing: the emulated person's own hand held the board.
        assert not np.any(episode["human_action"])


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_done_on_the_arm_ends_the_episode_and_training_and_its_recording_says_stopped(tmp_path):
    import os
    import pty

    from cli.commands.run_arm import hardware_config
    from cli.main import build_parser
    from control.teleop.keyboard import KeyboardHuman
    from learning.study.arm_session import live_on_arm
    from learning.study.live import LiveSession
    from learning.study.session import SessionConfig
    from twin.realtime.episode_status import StatusScreen

    args = build_parser().parse_args(
        ["train", "--backend", "can", "--can-interface", "virtual", "--can-channel", "done", "--emulate-arm",
         "--camera", "sim", "--board", "walled", "--human", "keyboard", "--out", str(tmp_path)]
    )  # fmt: skip
    config = SessionConfig("walled", "evl", 0, iterations=3, steps=30, validation_steps=20, ppo=ppo_profile("physical"))
    hardware = hardware_config(args, 0.1, person=("subject", 0), steps=30)
    master, slave = pty.openpty()
    human = KeyboardHuman(fd=slave)
    page = Page()
    press = lambda key: lambda: os.write(master, key)  # noqa: E731
    page.when("episode 1 of 3: press SPACE", press(b" "))
    page.when("episode 1 of 3 |", press(b"g"))  # the ball is where I want it
    page.when("validation episode: press SPACE", press(b" "))
    try:
        with live_on_arm(config, hardware) as place:
            result = LiveSession(config, tmp_path, human, dataclasses.replace(place, keys=human, screen=StatusScreen(None, (page,)))).run()
    finally:
        human.close()
        os.close(master)
        os.close(slave)
    assert result.finished and not page.actions, page.texts
    record = result.record
    assert [len(record["iterations"]), record["stopped_at"], record["stopped"]] == [1, 1, True]
    [row] = record["iterations"]
    assert row["stopped"] and 0 < row["steps"] < 30, "done ended the episode on the arm"
    assert read_episode(tmp_path / row["recording"]).meta["stopped"]
    assert record["validation"]["steps"] == 20 and not record["validation"]["stopped"]


@pytest.mark.parametrize(
    "extra, phrase",
    [
        ([], "--backend can needs --camera"),
        (["--camera", "sim", "--emulate-arm", "--meshcat"], "has no viewer yet"),
    ],
)
def test_a_live_session_on_the_arm_with_a_bad_hardware_option_is_one_line_and_writes_nothing(extra, phrase, tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["train", "--backend", "can", "--can-interface", "virtual", "--can-channel", "x",
            "--human", "udp:127.0.0.1:0", *extra, "--out", str(out)]  # fmt: skip
    code, _, err = twin_cli(argv, capsys)
    assert_one_error_line(code, err, "train", phrase)
    assert not out.exists()
