"""Recordings are self-describing, readable by numpy alone and never half-written."""

from __future__ import annotations

import json

import numpy as np
import pytest

import twin
import twin.recording
from cli.main import main
from twin.errors import OutputWriteError, RecordingError
from twin.recording import EpisodeRecording, episode_paths, new_recorder, read_episode
from twin.run import run_episode


def test_twin_run_records_each_episode_with_its_series_and_units(tmp_path, capsys):
    assert main(["run", "--board", "walled", "--episodes", "2", "--steps", "30", "--record", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "30 steps" in out and "real-time factor" in out
    paths = episode_paths(tmp_path)
    assert [p.name for p in paths] == ["episode_0000.npz", "episode_0001.npz"]
    with np.load(paths[0]) as data:  # numpy alone, no pickle
        meta = json.loads(str(data["meta"]))
        assert data["t"].shape == (31,)
        assert data["ball_position"].shape == (31, 2)
        assert data["joint_positions"].shape == (31, 6)
        assert data["action"].shape == data["human_action"].shape == (31, 2)
        assert np.all(np.diff(data["t"]) > 0)
    assert meta["board"] == "walled" and meta["steps"] == 31
    assert meta["fields"]["ball_position"] == {"unit": "m", "frame": "board", "columns": ["x", "y"]}
    assert meta["board_extent"] == [[-0.27, 0.27], [-0.17, 0.17]]


def test_an_interrupted_episode_keeps_what_was_recorded(tmp_path):
    env = twin.load("open", seed=0)
    calls = 0

    def policy(observation):
        nonlocal calls
        calls += 1
        if calls > 12:
            raise KeyboardInterrupt
        return np.zeros(2)

    path = tmp_path / "episode_0000.npz"
    with pytest.raises(KeyboardInterrupt):
        run_episode(env, policy, recording=EpisodeRecording(env, path))
    episode = read_episode(path)
    assert len(episode["t"]) == 13 and episode.meta["steps_run"] == 12


def test_a_crash_while_writing_leaves_no_half_file(tmp_path, monkeypatch):
    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(twin.recording.np, "savez_compressed", crash)
    with pytest.raises(OutputWriteError, match="could not be written: disk full"):
        twin.recording.write_episode(tmp_path / "episode_0000.npz", {"t": np.arange(3.0)}, {})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "content, message",
    [(b"not a zip", "not a readable .npz"), (None, "does not exist")],
)
def test_a_corrupt_or_missing_recording_gives_a_clear_error(tmp_path, content, message):
    path = tmp_path / "episode_0000.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        read_episode(path)


def test_a_file_of_another_format_is_refused(tmp_path):
    path = tmp_path / "episode_0000.npz"
    np.savez(path, meta=np.array(json.dumps({"format": "something-else"})), t=np.zeros(2))
    with pytest.raises(RecordingError, match="expected 'mico-board-twin/episode'"):
        read_episode(path)


def test_an_empty_recording_folder_is_refused(tmp_path):
    with pytest.raises(RecordingError, match="holds no episode_"):
        episode_paths(tmp_path)


def test_a_row_cut_short_by_an_interrupt_is_left_out_not_saved_half(tmp_path):
    recorder = twin.recording.EpisodeRecorder()
    recorder.append(t=0.0, ball_position=[0.0, 0.0])
    recorder.append(t=0.05)  # interrupted before ball_position of this row
    recorder.save(tmp_path / "episode_0000.npz")
    episode = read_episode(tmp_path / "episode_0000.npz")
    assert episode["t"].shape == (1,) and episode["ball_position"].shape == (1, 2)


def test_a_recording_without_a_target_keeps_the_episode_and_stamps_how_it_ended():
    env = twin.load("walled", seed=0, steps=20)
    recording = EpisodeRecording(env, meta={"robot": "level"})
    summary = run_episode(env, lambda observation: np.zeros(2), episode=4, recording=recording)
    assert summary.recording is None
    meta = recording.recorder.meta
    assert meta["robot"] == "level" and meta["episode"] == 4 and meta["steps_run"] == 20
    assert meta["fell"] is False and len(recording.recorder) == 21


def test_an_empty_recording_knows_the_size_of_its_rows_before_the_first():
    env = twin.load("walled", seed=0, steps=20)
    recording = EpisodeRecording(env, series={"ball_gap": "m"})
    env.reset()
    recording.start()
    described = recording.recorder.row_bytes()
    recording.append(ball_gap=0.0)
    assert described == recording.recorder.row_bytes() > 0


def test_a_loop_that_measures_its_own_rows_records_one_row_per_step_and_no_reset_row():
    env = twin.load("walled", seed=0, steps=20)
    recording = EpisodeRecording(env, series={"ball_gap": "m"})
    env.reset()
    recording.start()
    observation = env.task.latest_observation(env.physics)
    for step in range(3):
        recording.record_step(observation, t=step * 0.05, ball_gap=0.001 * step)
    recording.end(episode=2, fell=True)
    meta = recording.recorder.meta
    assert len(recording.recorder) == 3 and meta["steps_run"] == 3 and meta["fell"] is True
    assert recording.recorder.fields["ball_gap"] == ("m", "-", ("ball_gap",))
