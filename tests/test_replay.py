"""``twin replay`` plays a recorded episode as a meshcat animation, or says what is wrong."""

from __future__ import annotations

import numpy as np
import pytest

from cli.main import main
from twin.recording import read_episode, write_episode
from twin.viewer import MeshcatConnection


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 40-step episode on the walled board with the human rocking it (the sine human)."""
    folder = tmp_path_factory.mktemp("runs")
    assert main(["run", "--board", "walled", "--human", "sine", "--steps", "40", "--record", str(folder)]) == 0
    return folder / "episode_0000.npz"


def test_without_a_viewer_replay_says_what_the_recording_holds(recording, capsys):
    assert main(["replay", str(recording)]) == 0
    out = capsys.readouterr().out
    assert "board walled, 40 steps (2.0 s)" in out and "human sine" in out
    assert "--meshcat" in out


def test_a_missing_recording_is_one_clear_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "episode_0007.npz"), "--meshcat"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twin replay: error:") and "does not exist" in err


def test_a_corrupt_recording_is_one_clear_error(tmp_path, capsys):
    path = tmp_path / "episode_0000.npz"
    path.write_bytes(b"PK\x03\x04 not really a zip file")
    assert main(["replay", str(path), "--meshcat"]) == 2
    assert "is not a readable .npz file" in capsys.readouterr().err


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_recording_of_another_scene_version_is_refused(recording, tmp_path, capsys):
    episode = read_episode(recording)
    arrays = dict(episode.arrays, qpos=episode["qpos"][:, :-1])
    path = write_episode(tmp_path / "episode_0000.npz", arrays, episode.meta)
    with MeshcatConnection() as server:
        assert main(["replay", str(path), "--meshcat-url", server.zmq_url]) == 2
    assert "another version of the scene" in capsys.readouterr().err


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_replay_sends_the_episode_as_an_animation_with_one_keyframe_per_step(recording, capsys):
    episode = read_episode(recording)
    assert np.ptp(episode["qpos"], axis=0).max() > 0.01, (
        "the recording's qpos rows are all alike: the recorder must copy MjData.qpos each step"
    )
    with MeshcatConnection() as server:
        assert main(["replay", str(recording), "--meshcat-url", server.zmq_url]) == 0
        commands = server.scene_commands()
    assert f"meshcat: open {server.web_url}" in capsys.readouterr().out
    assert {"/meshcat/twin/ball/ball", "/meshcat/twin/board/plate"} <= {
        c["path"] for c in commands if c["type"] == "set_object"
    }
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    ball = clips["/meshcat/twin/ball"]
    assert ball["fps"] == pytest.approx(1 / episode.meta["control_timestep"])
    positions = {t["name"]: t["keys"] for t in ball["tracks"]}[".position"]
    assert [k["time"] for k in positions] == list(range(len(episode["t"])))
    # The ball rolls on the rocking board: its keyframes follow the recorded motion.
    xyz = np.array([k["value"] for k in positions])
    assert np.ptp(xyz, axis=0).max() > 0.01
    assert "/meshcat/twin/mico:link_1" in clips  # the arm moves too
