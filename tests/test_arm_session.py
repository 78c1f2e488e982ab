"""Sessions of Algorithm 1 on the arm over CAN (the emulated setup) and Table I's profiles."""

from __future__ import annotations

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
        "--method", "evl", "--profile", "physical", "--iterations", "3", "--steps", "30", "--out", str(out),
    ]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=380)
    assert run.returncode == 0, run.stderr[-3000:]
    [session] = load_sessions([out / "session.json"])  # what twin compare reads
    assert [row["steps"] for row in session["iterations"]] == [30, 30, 30]
    assert session["validation"]["steps"] == 30
    assert len(list((out / "reward_maps").glob("map_*.npz"))) == 4, "the reward learned after each episode"
    start = twin.load("walled").task.info.p_board_ball_start[:2]
    for row in session["iterations"]:
        episode = read_episode(out / row["recording"])
        assert episode.meta["control_timestep"] == 0.1
        # Each episode begins with a ball at rest on its start mark, a new one if the last fell.
        assert np.linalg.norm(episode["ball_position"][0] - start) < 0.02
        # The policy drove the arm: its measured joints moved during the episode.
        assert np.ptp(episode["joint_positions"], axis=0).max() > np.deg2rad(0.5)


def test_train_on_the_arm_without_its_camera_is_one_clear_line(tmp_path, capsys):
    argv = ["train", "--backend", "can", "--can-interface", "virtual", "--can-channel", "x", "--out", str(tmp_path / "s")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--backend can needs --camera" in err[-1]


@pytest.mark.timeout(120)
def test_the_learning_bench_takes_the_feedback_gaps_while_ppo_learns():
    from learning.bench import bench_can_learning

    figures = bench_can_learning(seconds=1.0)
    for run in ("", "_loaded", "_normal_gateway", "_loaded_normal_gateway"):
        assert figures[f"can_learning_steps_per_s{run}"] > 0
        p99, worst = figures[f"can_feedback_gap_p99_ms_learning{run}"], figures[f"can_feedback_gap_max_ms_learning{run}"]
        assert 0 < p99 <= worst < 1000, "gaps of 10 ms state frames were taken in while PPO ran"
        # The emulated gateway's own cycles are due every 10 ms: its longest gap is at least that.
        assert 9 < figures[f"can_gateway_gap_max_ms_learning{run}"] < 1000
    assert figures["can_gateway_realtime"] in (0.0, 1.0)
