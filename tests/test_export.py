"""twin export: recordings read back from a LeRobot v3.0 dataset and from MCAP logs equal
the .npz files, and the dataset's meta follows lerobot's own v3 rules.

The rules checked are those of huggingface/lerobot@7427f31801f944f5ec9ce53cda02862ce7d1638b:
src/lerobot/datasets/utils.py (DatasetInfo's fields, the path templates, chunking),
src/lerobot/utils/constants.py (DEFAULT_FEATURES), src/lerobot/datasets/compute_stats.py
(the statistics of each feature) and src/lerobot/datasets/dataset_metadata.py (an
episode's row: its frames' index range and where its data lies).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader

import twin.export.mcap_log
from cli.main import main
from twin.export.mcap_log import read_series
from twin.recording import episode_paths, read_episode, write_episode
from twin.viewer.overlays import load_reward_map, reward_at

# lerobot's DatasetInfo fields, DEFAULT_FEATURES and stats keys, as its source writes them.
DATASET_INFO_FIELDS = {
    "codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks", "chunks_size",
    "data_files_size_in_mb", "video_files_size_in_mb", "data_path", "video_path", "robot_type", "splits", "tools",
}
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
STATS_KEYS = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
DEFAULT_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
STATE = ("ball_position", "ball_velocity", "board_angles", "joint_positions")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """A twin run of two episodes, a teleop episode and a short session, made by the commands."""
    root = tmp_path_factory.mktemp("recordings")
    assert main(["run", "--board", "walled", "--episodes", "2", "--steps", "40", "--record", str(root / "run")]) == 0
    assert main(["teleop", "--board", "walled", "--input", "udp:127.0.0.1:0", "--seconds", "1",
                 "--record", str(root / "teleop")]) == 0
    assert main(["train", "--board", "walled", "--iterations", "2", "--steps", "40", "--out", str(root / "session")]) == 0
    return root


@pytest.fixture(scope="module")
def dataset(recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("lerobot") / "dataset"
    paths = [recordings / "run", recordings / "session"]
    assert main(["export", *map(str, paths), "--format", "lerobot", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def logs(recordings, tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "logs"
    paths = [recordings / "run", recordings / "teleop", recordings / "session"]
    assert main(["export", *map(str, paths), "--format", "mcap", "--out", str(out)]) == 0
    return out


def _expected_order(recordings: Path, teleop: bool = False) -> list[Path]:
    """Training episodes in the order given, then the session's validation."""
    return [
        *episode_paths(recordings / "run"), *(episode_paths(recordings / "teleop") if teleop else []),
        *episode_paths(recordings / "session" / "recordings"), *episode_paths(recordings / "session" / "validation"),
    ]


def _episodes_table(dataset: Path) -> dict[str, list]:
    return pq.read_table(dataset / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pydict()


def _frames(dataset: Path) -> dict[str, np.ndarray]:
    """The data's columns as numpy arrays of the parquet's own dtype: (N,) or (N, width)."""
    table = pq.read_table(dataset / "data" / "chunk-000" / "file-000.parquet")
    out = {}
    for name in table.column_names:
        column = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(column.type):
            out[name] = column.flatten().to_numpy(zero_copy_only=False).reshape(len(column), column.type.list_size)
        else:
            out[name] = column.to_numpy(zero_copy_only=False)
    return out


@pytest.mark.slow
def test_a_dataset_lists_every_training_episode_then_the_validation_and_says_so_in_its_splits(recordings, dataset):
    episodes = _episodes_table(dataset)
    assert [Path(p) for p in episodes["twin/recording"]] == _expected_order(recordings)
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert info["splits"] == {"train": "0:4", "validation": "4:5"}
    assert episodes["twin/split"] == ["train"] * 4 + ["validation"]


@pytest.mark.slow
def test_a_dataset_read_back_with_pyarrow_equals_the_recordings(dataset):
    frames, episodes = _frames(dataset), _episodes_table(dataset)
    for k, recording in enumerate(episodes["twin/recording"]):
        episode = read_episode(recording)
        rows = slice(episodes["dataset_from_index"][k], episodes["dataset_to_index"][k])
        n = len(episode["t"])
        state64 = np.concatenate([episode[name].reshape(n, -1) for name in STATE], axis=1)
        state, action = frames["observation.state"][rows], frames["action"][rows]
        # float32 as LeRobot's features say, rounded to nearest: within half a float32 ulp.
        assert state.dtype == action.dtype == np.float32
        assert np.array_equal(state, state64.astype(np.float32))
        assert np.all(np.abs(state - state64) <= np.abs(state64) * 2.0**-24 + 1e-45)
        assert np.array_equal(action, episode["action"].astype(np.float32))
        for name in ("t", "human_action", "grip_force", "robot_target", "human_target", "joint_targets", "qpos", "mocap_pose"):
            assert np.array_equal(frames[f"observation.{name}"][rows].reshape(episode[name].shape), episode[name]), name
        assert np.array_equal(frames["frame_index"][rows], np.arange(n))
        assert np.all(frames["episode_index"][rows] == k)
        assert frames["next.done"][rows].tolist() == [False] * (n - 1) + [True]
        assert np.allclose(frames["timestamp"][rows], np.arange(n) / 20, atol=1e-6)


def test_info_json_follows_lerobots_v3_rules(dataset):
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert set(info) <= DATASET_INFO_FIELDS, "lerobot warns on fields DatasetInfo lacks and drops them"
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20 and isinstance(info["fps"], int)
    assert info["data_path"] == DEFAULT_DATA_PATH and info["video_path"] is None
    assert info["chunks_size"] == 1000 and info["data_files_size_in_mb"] > 0 and info["video_files_size_in_mb"] > 0
    features = info["features"]
    for name, spec in DEFAULT_FEATURES.items():
        assert features[name] == spec
    for name, ft in features.items():
        assert ft["dtype"] in ("float32", "float64", "int64", "bool"), name
        assert isinstance(ft["shape"], list) and all(isinstance(d, int) and d > 0 for d in ft["shape"])
        assert ft["names"] is None or len(ft["names"]) == ft["shape"][0], name
    assert features["observation.state"]["names"][:2] == ["ball_position.x", "ball_position.y"]
    assert features["action"] == {"dtype": "float32", "shape": [2], "names": ["roll_rate", "pitch_rate"]}
    episodes = _episodes_table(dataset)
    assert info["total_episodes"] == len(episodes["episode_index"]) == 5
    assert info["total_frames"] == sum(episodes["length"]) == pq.read_metadata(dataset / "data/chunk-000/file-000.parquet").num_rows
    assert info["total_tasks"] == pq.read_table(dataset / "meta" / "tasks.parquet").num_rows == 2
    # Every column of the data is a feature and every feature a column, of its dtype.
    schema = pq.read_schema(dataset / "data/chunk-000/file-000.parquet")
    assert schema.names == list(features)
    # Shape (n,) is datasets.Sequence(length=n), a fixed-size list; shape (1,) a plain value.
    assert schema.field("action").type.equals(pa.list_(pa.float32(), 2))
    assert schema.field("index").type == pa.int64() and schema.field("timestamp").type == pa.float32()


def test_stats_json_describes_every_feature_over_every_frame(dataset):
    stats = json.loads((dataset / "meta" / "stats.json").read_text())
    info = json.loads((dataset / "meta" / "info.json").read_text())
    frames = _frames(dataset)
    assert set(stats) == set(info["features"])
    for name, ft in info["features"].items():
        assert set(stats[name]) == STATS_KEYS, name
        assert stats[name]["count"] == [info["total_frames"]]
        values = frames[name].reshape(info["total_frames"], -1).astype(float)
        for key in STATS_KEYS - {"count"}:
            assert len(stats[name][key]) == ft["shape"][0], (name, key)
        assert np.array_equal(stats[name]["min"], values.min(axis=0)) and np.array_equal(stats[name]["max"], values.max(axis=0))
        assert np.allclose(stats[name]["mean"], values.mean(axis=0)) and np.allclose(stats[name]["q50"], np.median(values, axis=0))


def test_the_episode_index_says_where_each_episodes_frames_lie(dataset):
    episodes, frames = _episodes_table(dataset), _frames(dataset)
    info = json.loads((dataset / "meta" / "info.json").read_text())
    assert episodes["episode_index"] == list(range(5))
    assert episodes["dataset_from_index"][0] == 0 and episodes["dataset_to_index"][-1] == info["total_frames"]
    assert episodes["dataset_from_index"][1:] == episodes["dataset_to_index"][:-1]
    assert [b - a for a, b in zip(episodes["dataset_from_index"], episodes["dataset_to_index"])] == episodes["length"]
    assert np.array_equal(frames["index"], np.arange(info["total_frames"]))
    tasks = pq.read_table(dataset / "meta" / "tasks.parquet")
    # pandas reads the task string back as the index, as lerobot looks tasks up.
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    task_of = dict(zip(tasks.column("task_index").to_pylist(), tasks.column("task").to_pylist()))
    for k in range(5):
        rows = slice(episodes["dataset_from_index"][k], episodes["dataset_to_index"][k])
        assert {task_of[int(i)] for i in frames["task_index"][rows]} == set(episodes["tasks"][k])
        path = dataset / info["data_path"].format(chunk_index=episodes["data/chunk_index"][k], file_index=episodes["data/file_index"][k])
        assert path.is_file()
        for name in ("observation.state", "index"):
            assert np.array_equal(episodes[f"stats/{name}/min"][k], frames[name][rows].reshape(len(frames[name][rows]), -1).min(axis=0))
    assert "walled board" in episodes["tasks"][0][0] and "robot level" in episodes["tasks"][0][0]
    assert "robot evl" in episodes["tasks"][4][0]
    assert pq.ParquetFile(dataset / "data/chunk-000/file-000.parquet").num_row_groups == 5  # one per episode


def test_each_episodes_meta_is_carried_into_the_dataset(dataset):
    episodes = _episodes_table(dataset)
    twin_json = json.loads((dataset / "meta" / "twin.json").read_text())
    for k, recording in enumerate(episodes["twin/recording"]):
        meta = read_episode(recording).meta
        assert json.loads(episodes["twin/meta"][k]) == {key: v for key, v in meta.items() if key != "fields"}
        assert twin_json["episodes"][k]["meta"] == meta
        assert episodes["twin/board"][k] == "walled" and episodes["twin/backend"][k] == "sim"
        assert episodes["twin/seed"][k] == meta["seed"]
        assert episodes["twin/method"][k] == meta.get("method", meta.get("robot"))
    assert twin_json["units"]["observation.state"]["ball_position"] == {"unit": "m", "frame": "board"}
    assert twin_json["units"]["observation.joint_targets"] == {"unit": "rad", "frame": "joint"}


def test_a_dataset_larger_than_a_data_file_goes_on_in_the_next_file_with_whole_episodes(recordings, tmp_path):
    from twin.export.lerobot import write_lerobot
    from twin.export.source import collect_sources

    sources = collect_sources([recordings / "run", recordings / "session"])
    info = write_lerobot(sources, tmp_path, file_rows=90)  # two 41-row episodes a file
    episodes = pq.read_table(tmp_path / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert list(zip(episodes["data/chunk_index"], episodes["data/file_index"])) == [(0, 0), (0, 0), (0, 1), (0, 1), (0, 2)]
    for k in range(info["total_episodes"]):
        path = tmp_path / info["data_path"].format(chunk_index=0, file_index=episodes["data/file_index"][k])
        data = pq.read_table(path).to_pydict()
        rows = [i for i, e in enumerate(data["episode_index"]) if e == k]
        assert [data["index"][i] for i in rows] == list(range(episodes["dataset_from_index"][k], episodes["dataset_to_index"][k]))


def test_a_study_folder_exports_every_session_below_it_but_those_set_aside(recordings, tmp_path):
    sessions = tmp_path / "study" / "sessions" / "walled"
    for name in ("evl/subject_00", "evl/subject_01", "evl/subject_02.unfinished-1"):
        shutil.copytree(recordings / "session", sessions / name)
    assert main(["export", str(tmp_path / "study"), "--format", "lerobot", "--out", str(tmp_path / "dataset")]) == 0
    episodes = _episodes_table(tmp_path / "dataset")
    names = [str(Path(p).relative_to(sessions)) for p in episodes["twin/recording"]]
    assert names == [
        "evl/subject_00/recordings/episode_0000.npz", "evl/subject_00/recordings/episode_0001.npz",
        "evl/subject_01/recordings/episode_0000.npz", "evl/subject_01/recordings/episode_0001.npz",
        "evl/subject_00/validation/episode_0000.npz", "evl/subject_01/validation/episode_0000.npz",
    ]
    assert episodes["twin/reward"][2] == "reward map reward_maps/map_0000.npz at the ball"


def test_a_sessions_discarded_episodes_are_left_out_unless_asked_for(recordings, tmp_path):
    session = tmp_path / "session"
    shutil.copytree(recordings / "session", session)
    record = json.loads((session / "session.json").read_text())
    kept, dropped = record["iterations"][:1], record["iterations"][1:]
    record.update(iterations=kept, discarded=[{**row, "discarded": "re_record", "why": "the person pressed R"} for row in dropped])
    (session / "session.json").write_text(json.dumps(record))
    assert main(["export", str(session), "--format", "lerobot", "--out", str(tmp_path / "kept")]) == 0
    assert main(["export", str(session), "--format", "lerobot", "--out", str(tmp_path / "all"), "--include-discarded"]) == 0
    names = {out: [Path(p).relative_to(session).as_posix() for p in _episodes_table(tmp_path / out)["twin/recording"]]
             for out in ("kept", "all")}
    assert names["kept"] == ["recordings/episode_0000.npz", "validation/episode_0000.npz"]
    assert names["all"] == ["recordings/episode_0000.npz", "recordings/episode_0001.npz", "validation/episode_0000.npz"]


def test_a_teleop_session_is_a_dataset_of_its_own_with_its_input_series(recordings, tmp_path, capsys):
    out = tmp_path / "teleop"
    assert main(["export", str(recordings / "teleop"), "--format", "lerobot", "--out", str(out)]) == 0
    episode, frames = read_episode(episode_paths(recordings / "teleop")[0]), _frames(out)
    for name in ("input_latency", "input_silent"):
        assert np.array_equal(frames[f"observation.{name}"].ravel(), episode[name], equal_nan=True), name
    assert "the person teleoperating" in _episodes_table(out)["tasks"][0][0]
    # With the run's episodes, which have no input series, the features would differ.
    argv = ["export", str(recordings / "run"), str(recordings / "teleop"), "--format", "lerobot", "--out", str(tmp_path / "mixed")]
    line = _refused(argv, capsys)
    assert "differ in series input_latency, input_silent" in line and not (tmp_path / "mixed").exists()


def test_mcap_logs_read_back_with_the_mcap_reader_equal_the_recordings_to_the_last_bit(recordings, logs):
    paths = sorted(logs.glob("*.mcap"))
    assert [p.name for p in paths] == [f"episode_{k:04d}.mcap" for k in range(6)]
    for path, recording in zip(paths, _expected_order(recordings, teleop=True), strict=True):
        episode, back = read_episode(recording), read_series(path)
        assert set(back) == set(episode.arrays) | {"reward"}
        for name, values in episode.arrays.items():
            assert np.array_equal(back[name].reshape(values.shape), values, equal_nan=True), (path.name, name)


def test_an_mcap_log_has_schemas_on_its_topics_and_the_episodes_meta(recordings, logs):
    with open(logs / "episode_0000.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    topics = {c.topic: c for c in summary.channels.values()}
    assert {"/ball", "/board", "/joints", "/commands/robot", "/commands/human", "/reward", "/ball/pose"} <= set(topics)
    for channel in topics.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        assert json.loads(schema.data)["type"] == "object"
    assert summary.schemas[topics["/ball/pose"].schema_id].name == "foxglove.PoseInFrame"
    assert topics["/ball"].metadata["ball_position"] == "[m] board"
    meta = read_episode(episode_paths(recordings / "run")[0]).meta
    assert {k: json.loads(v) if k not in ("board", "format", "human", "robot", "run") else v
            for k, v in metadata["episode"].items()} == meta
    assert summary.statistics.message_count == len(topics) * meta["steps"]


@pytest.mark.slow
def test_every_mcap_message_is_valid_under_its_channels_json_schema(logs):
    import jsonschema

    schemas = {}
    with open(logs / "episode_0002.mcap", "rb") as fh:  # the teleop episode: its input series too
        messages = list(make_reader(fh).iter_messages())
    for schema, channel, message in messages:
        schemas[channel.topic] = json.loads(schema.data)
        jsonschema.validate(json.loads(message.data), schemas[channel.topic])
    assert len(schemas) == 11 and len(messages) == 11 * 21  # one message per topic and row
    ball = next(json.loads(m.data) for _, c, m in messages if c.topic == "/ball")
    del ball["ball_velocity"]["vy"]
    with pytest.raises(jsonschema.ValidationError, match="'vy' is a required property"):
        jsonschema.validate(ball, schemas["/ball"])


def test_a_sessions_reward_is_its_reward_map_at_the_ball_and_a_runs_the_twins_own(recordings, logs):
    session = recordings / "session"
    episode = read_episode(session / "recordings" / "episode_0001.npz")
    values, extent = load_reward_map(str(session / "reward_maps" / "map_0001.npz"))
    expected = [reward_at(values, extent, p) for p in episode["ball_position"]]
    assert np.array_equal(read_series(logs / "episode_0004.mcap")["reward"].ravel(), expected)
    assert np.all(read_series(logs / "episode_0000.mcap")["reward"] == 1.0)  # the ball stayed on the board
    # The validation is played in the twin without a map: the twin's own reward.
    assert np.all(read_series(logs / "episode_0005.mcap")["reward"] == 1.0)


def test_an_episode_of_a_session_given_on_its_own_still_finds_its_reward_map(recordings, logs, tmp_path):
    alone = recordings / "session" / "recordings" / "episode_0001.npz"
    assert main(["export", str(alone), "--format", "mcap", "--out", str(tmp_path / "one")]) == 0
    assert np.array_equal(read_series(tmp_path / "one" / "episode_0000.mcap")["reward"],
                          read_series(logs / "episode_0004.mcap")["reward"])
    assert not np.all(read_series(logs / "episode_0004.mcap")["reward"] == 1.0)  # a map's values, not the twin's


def _refused(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.slow
def test_an_existing_output_is_refused_in_one_line_and_left_as_it_was(recordings, tmp_path, capsys):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep.txt").write_text("mine")
    for fmt in ("lerobot", "mcap"):
        line = _refused(["export", str(recordings / "run"), "--format", fmt, "--out", str(tmp_path / "taken")], capsys)
        assert line.startswith("twin export: error: Export output") and "already exists" in line
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["keep.txt"]


@pytest.mark.parametrize("out, message", [
    ("/proc/nope/ds", "its folder '/proc/nope' cannot be created"),
    ("", "the path is empty"),
    ("notes.txt/ds", "is a file, not a folder"),
])
@pytest.mark.slow
def test_an_output_that_cannot_be_made_is_one_line_before_a_recording_is_read(tmp_path, capsys, monkeypatch, out, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("x")
    line = _refused(["export", "no-such-recordings", "--format", "lerobot", "--out", out], capsys)
    assert line.startswith("twin export: error: Export output") and message in line


def test_a_recording_of_another_version_is_refused_and_nothing_is_written(recordings, tmp_path, capsys):
    episode = read_episode(episode_paths(recordings / "run")[0])
    newer = {k: v for k, v in episode.meta.items() if k != "fields"} | {"version": 99}
    write_episode(tmp_path / "rec" / "episode_0000.npz", episode.arrays, newer, {})
    line = _refused(["export", str(tmp_path / "rec"), "--format", "lerobot", "--out", str(tmp_path / "out")], capsys)
    assert "meta version 99 (written by a newer twin)" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]


def test_a_recording_without_rows_is_refused_naming_it(recordings, tmp_path, capsys):
    episode = read_episode(episode_paths(recordings / "run")[0])
    meta = {k: v for k, v in episode.meta.items() if k != "fields"} | {"steps_run": 0, "steps": 0}
    write_episode(tmp_path / "rec" / "episode_0000.npz", {k: v[:0] for k, v in episode.arrays.items()}, meta, {})
    line = _refused(["export", str(tmp_path / "rec"), "--format", "mcap", "--out", str(tmp_path / "out")], capsys)
    assert "episode_0000.npz' has no rows" in line and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_recordings_of_mixed_boards_are_refused_naming_both(recordings, tmp_path, capsys):
    assert main(["run", "--board", "open", "--steps", "5", "--record", str(tmp_path / "open")]) == 0
    capsys.readouterr()
    argv = ["export", str(recordings / "run"), str(tmp_path / "open"), "--format", "mcap", "--out", str(tmp_path / "out")]
    line = _refused(argv, capsys)
    assert "2 values of board: 'walled'" in line and "'open'" in line and "export each board on its own" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("stop, code, last_line", [
    (OSError(28, "No space left on device"), 2, "nothing half written"),
    (KeyboardInterrupt(), 130, "twin export: interrupted"),
])
@pytest.mark.slow
def test_an_export_stopped_part_way_leaves_no_output_and_no_temporary_folder(
    recordings, tmp_path, capsys, monkeypatch, stop, code, last_line
):
    write = twin.export.mcap_log.write_mcap
    written = []

    def stopped_after_one(source, path):
        if written:
            raise stop
        written.append(write(source, path))

    monkeypatch.setattr(twin.export.mcap_log, "write_mcap", stopped_after_one)
    assert main(["export", str(recordings / "run"), "--format", "mcap", "--out", str(tmp_path / "out")]) == code
    assert last_line in capsys.readouterr().err
    assert written and list(tmp_path.iterdir()) == []


def test_an_unknown_format_names_the_valid_ones(recordings, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["export", str(recordings / "run"), "--format", "rosbag", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "invalid choice: 'rosbag'" in err and "lerobot" in err and "mcap" in err


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_hardware_episode_exports_its_torques_currents_and_gaps_in_both_formats(tmp_path):
    argv = [
        sys.executable, "-m", "cli.main", "run", "--backend", "can", "--can-interface", "virtual",
        "--can-channel", f"twin-export-{uuid.uuid4().hex[:8]}", "--emulate-arm", "--camera", "sim",
        "--board", "walled", "--human", "sine", "--steps", "30", "--record", str(tmp_path / "hw"),
    ]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr[-2000:]
    episode = read_episode(tmp_path / "hw" / "episode_0000.npz")
    assert main(["export", str(tmp_path / "hw"), "--format", "lerobot", "--out", str(tmp_path / "dataset")]) == 0
    assert main(["export", str(tmp_path / "hw"), "--format", "mcap", "--out", str(tmp_path / "logs")]) == 0
    frames, back = _frames(tmp_path / "dataset"), read_series(tmp_path / "logs" / "episode_0000.mcap")
    for name in ("joint_torques", "joint_currents", "ball_gap", "joint_gap", "ball_seen"):
        values = episode[name]
        assert np.array_equal(frames[f"observation.{name}"].reshape(values.shape), values, equal_nan=True), name
        assert np.array_equal(back[name].reshape(values.shape), values, equal_nan=True), name
    assert np.all(np.isnan(frames["observation.joint_currents"]))  # the CAN frames carry no current
    assert _episodes_table(tmp_path / "dataset")["twin/backend"] == ["can"]


def test_the_export_benchmark_reports_both_formats_frames_per_second():
    from cli.bench import parts
    from twin.bench.export import bench_export

    figures = bench_export(episodes=1, steps=10)
    assert set(figures) == {"export_frames_per_s_lerobot", "export_frames_per_s_mcap"}
    assert all(value > 0 for value in figures.values()) and "export" in parts()
