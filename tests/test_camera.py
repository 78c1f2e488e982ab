"""The ball camera finds the ball on the twin's rendered board to a few mm, or says it cannot."""

from __future__ import annotations

import json

import cv2
import mujoco
import numpy as np
import pytest

import twin
from cli.main import main
from twin.bench.camera import bench_tracker, random_views, stage
from twin.camera.calibration import CameraCalibration
from twin.camera.charuco import CharucoTarget, calibrate
from twin.camera.errors import CalibrationError, CameraError
from twin.camera.markers import (
    DICTIONARY_ID,
    MARKER_CELLS,
    QUIET_CELLS,
    board_layout,
    layout_from_model,
    marker_image,
    texture_path,
)
from twin.camera.sources import SimCamera, VideoSource, open_source, parse_source
from twin.camera.tracker import BallTracker
from twin.errors import UnknownNameError
from twin.scene import BOARDS, build_spec, load_model

WIDTH, HEIGHT = 640, 480
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)


def project(env, camera: SimCamera, p_board: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of board-frame points (N, 3) [m], from the true camera and board poses."""
    d = env.physics.data.ptr
    p_wb, R_wb = env.physics.board_pose()
    # MuJoCo's camera looks along -z with y up; OpenCV's along +z with y down.
    R_wc = d.cam_xmat[camera.camera_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    p_cam = (p_wb + p_board @ R_wb.T - d.cam_xpos[camera.camera_id]) @ R_wc
    K = camera.calibration().camera_matrix
    return p_cam[:, :2] / p_cam[:, 2:] @ K[:2, :2].T + K[:2, 2]


@pytest.fixture(scope="module", params=BOARDS)
def scene(request):
    """(board, env, SimCamera, BallTracker) with the exact intrinsics of the rendered camera."""
    env = twin.load(request.param, seed=0)
    env.reset()
    camera = SimCamera(env.physics)
    tracker = BallTracker.for_board(request.param, camera.calibration())
    yield request.param, env, camera, tracker
    camera.close()


def ball_pixel(env, camera) -> np.ndarray:
    p_board_ball = env.physics.ball_in_board()[0]
    return project(env, camera, p_board_ball[None])[0]


def marker_quads(env, camera, ids) -> list[np.ndarray]:
    """Image quads of the markers ``ids`` with their white quiet zones."""
    layout = board_layout(env.task.info.name)
    scale = (MARKER_CELLS + 2 * QUIET_CELLS) / MARKER_CELLS
    quads = []
    for i in ids:
        c = layout.corners_board[layout.ids.index(i)]
        quads.append(project(env, camera, c.mean(0) + scale * (c - c.mean(0))))
    return quads


# -- markers ----------------------------------------------------------------------------


@pytest.mark.parametrize("board", BOARDS)
def test_every_marker_texture_is_the_marker_its_geom_is_named_for(board):
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(DICTIONARY_ID), cv2.aruco.DetectorParameters()
    )
    for marker_id in board_layout(board).ids:
        committed = cv2.imread(str(texture_path(marker_id)), cv2.IMREAD_GRAYSCALE)
        np.testing.assert_array_equal(committed, marker_image(marker_id))
        _, ids, _ = detector.detectMarkers(committed)
        assert ids is not None and ids.ravel().tolist() == [marker_id]


def test_the_boards_use_different_markers():
    walled, open_ = (set(board_layout(b).ids) for b in BOARDS)
    assert len(walled) == len(open_) == 4 and not walled & open_


@pytest.mark.parametrize("board", BOARDS)
def test_the_marker_geoms_change_no_mass_inertia_or_contact_of_the_board(board):
    spec, _ = build_spec(board)
    bare, _ = build_spec(board)
    for geom in [g for g in bare.geoms if g.name.startswith("aruco_")]:
        bare.delete(geom)
    with_markers, without = spec.compile(), bare.compile()
    body = with_markers.body("board").id
    assert with_markers.body_mass[body] == without.body_mass[body]
    np.testing.assert_array_equal(with_markers.body_inertia[body], without.body_inertia[body])
    np.testing.assert_array_equal(with_markers.body_ipos[body], without.body_ipos[body])
    markers = [g for g in range(with_markers.ngeom) if with_markers.geom(g).name.startswith("aruco_")]
    assert len(markers) == 4
    assert all(with_markers.geom_contype[g] == 0 and with_markers.geom_conaffinity[g] == 0 for g in markers)


def test_a_layout_needs_square_box_markers():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="board"><geom name="aruco_1" type="box" size="0.03 0.02 0.001"/>'
        "</body></worldbody></mujoco>"
    )
    with pytest.raises(twin.errors.AssetError, match="square top"):
        layout_from_model(model)


@pytest.mark.slow
def test_the_marker_corners_of_the_layout_land_on_the_rendered_corners(scene):
    board, env, camera, tracker = scene
    stage(env, np.radians([9.0, -12.0]), env.task.info.p_board_ball_start[:2])
    gray = cv2.cvtColor(camera.read(), cv2.COLOR_BGR2GRAY)
    corners, ids, _ = tracker._detector.detectMarkers(gray)
    layout = board_layout(board)
    assert sorted(ids.ravel().tolist()) == sorted(layout.ids)
    for marker_id, c in zip(ids.ravel(), corners):
        c = c.reshape(4, 2).astype(np.float32)
        cv2.cornerSubPix(gray, c, (3, 3), (-1, -1), SUBPIX_CRITERIA)
        expected = project(env, camera, layout.corners_board[layout.ids.index(int(marker_id))])
        assert np.abs(c - expected).max() < 0.5, (marker_id, c, expected)


@pytest.mark.parametrize("board", BOARDS)
def test_the_overhead_camera_sees_the_whole_board_at_the_largest_tilts(board):
    env = twin.load(board, seed=0)
    env.reset()
    camera = SimCamera(env.physics)
    info = env.task.info
    (x0, x1), (y0, y1) = info.plate_extent
    wall_height = 0.04
    points = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (-0.01, wall_height)])
    tilt = env.task.max_tilt
    for roll in (-tilt, tilt):
        for pitch in (-tilt, tilt):
            stage(env, np.array([roll, pitch]), info.p_board_ball_start[:2])
            uv = project(env, camera, points)
            margin = 20  # [px]
            inside = (uv >= margin) & (uv <= [WIDTH - 1 - margin, HEIGHT - 1 - margin])
            assert np.all(inside), (roll, pitch, uv)
    camera.close()


# -- tracking ---------------------------------------------------------------------------


def tracking_errors_mm(board: str, n: int, seed: int, shadows: bool) -> list[float]:
    errors, camera = [], None
    for env, xy in random_views(board, n, seed=seed):
        if camera is None:
            camera = SimCamera(env.physics, shadows=shadows)
            tracker = BallTracker.for_board(board, camera.calibration())
        result = tracker.track(camera.read())
        assert result.seen, result.reason
        errors.append(1e3 * np.linalg.norm(result.position_board - xy))
    camera.close()
    return errors


@pytest.mark.timeout(120)
@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.slow
def test_the_tracker_is_within_3_mm_of_the_truth_at_random_tilts_and_places(board):
    errors = tracking_errors_mm(board, n=6, seed=11, shadows=False)
    assert np.median(errors) <= 3.0 and max(errors) <= 5.0, errors


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_shadows_do_not_disturb_the_tracker():
    errors = tracking_errors_mm("walled", n=3, seed=12, shadows=True)
    assert max(errors) <= 3.0, errors


def test_the_ball_one_radius_above_the_plate_is_corrected_for_parallax(scene):
    board, env, camera, tracker = scene
    # Far from the camera's axis the parallax of the ball's centre is largest.
    xy = env.task.info.ball_extent[:, 0] + 0.02
    stage(env, np.zeros(2), xy)
    frame = camera.read()
    lifted = tracker.track(frame)
    # Radius ~0: the ray meets the plate itself (the area check cannot apply to such a ball).
    on_plate = BallTracker(tracker.calibration, tracker.markers, 1e-9, area_range=(0, np.inf)).track(frame)
    assert np.linalg.norm(lifted.position_board - xy) < 1e-3
    assert np.linalg.norm(on_plate.position_board - xy) > 4e-3


def test_a_ball_that_leaves_the_view_is_not_seen_and_its_last_place_is_not_repeated(scene):
    board, env, camera, tracker = scene
    stage(env, np.radians([5.0, 5.0]), np.array([0.05, 0.05]))
    assert tracker.track(camera.read()).seen
    physics = env.physics
    ball = physics.model.ptr.jnt_qposadr[physics.model.ptr.joint("ball").id]
    physics.data.ptr.qpos[ball : ball + 3] = [0.0, 0.75, -0.5]  # under the table
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    result = tracker.track(camera.read())
    assert not result.seen and result.position_board is None
    assert result.n_markers == 4 and "no ball" in result.reason


def test_a_ball_beside_the_board_is_not_taken_for_one_on_it(scene):
    board, env, camera, tracker = scene
    stage(env, np.zeros(2), np.zeros(2))
    physics = env.physics
    ball = physics.model.ptr.jnt_qposadr[physics.model.ptr.joint("ball").id]
    physics.data.ptr.qpos[ball : ball + 3] = [0.40, 0.75, 0.02]  # on the table, in view
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    frame = camera.read()
    assert tracker.colour.mask(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)).any()  # it is in view
    result = tracker.track(frame)
    assert not result.seen and result.position_board is None, result


def test_a_ball_past_the_plates_edge_is_off_the_board(scene):
    board, env, camera, tracker = scene
    # In the board's plane but 3 cm past its +x edge, as a ball falling off passes it.
    x_out = env.task.info.plate_extent[0, 1] + 0.03
    stage(env, np.zeros(2), np.array([x_out, 0.0]))
    result = tracker.track(camera.read())
    assert not result.seen and result.position_board is None
    assert "off the board" in result.reason, result


def test_a_half_hidden_ball_is_not_seen_rather_than_misplaced(scene):
    board, env, camera, tracker = scene
    stage(env, np.zeros(2), np.array([0.0, 0.05]))
    frame = camera.read()
    u, v = np.round(ball_pixel(env, camera)).astype(int)
    board_colour = frame[v + 40, u].tolist()
    frame[v - 25 : v + 25, u : u + 25] = board_colour
    result = tracker.track(frame)
    assert not result.seen and "area" in result.reason, result


def test_covering_markers_leaves_the_ball_seen_with_three_and_not_seen_with_two(scene):
    board, env, camera, tracker = scene
    xy = np.array([-0.03, 0.04])
    stage(env, np.radians([-6.0, 10.0]), xy)
    frame = camera.read()
    ids = board_layout(board).ids
    quads = marker_quads(env, camera, ids)
    covered = frame.copy()
    cv2.fillConvexPoly(covered, np.round(quads[0]).astype(np.int32), (0, 0, 0))
    three = tracker.track(covered)
    assert three.seen and three.n_markers == 3
    assert np.linalg.norm(three.position_board - xy) < 3e-3
    cv2.fillConvexPoly(covered, np.round(quads[2]).astype(np.int32), (0, 0, 0))
    two = tracker.track(covered)
    assert not two.seen and two.position_board is None and two.n_markers == 2
    assert "saw 2 of the board's 4 markers (need 3)" in two.reason


@pytest.mark.parametrize(
    "frame, reason",
    [
        (None, "no frame"),
        (np.zeros((HEIGHT, WIDTH, 3), np.float32), "float32"),
        (np.zeros((240, 320, 3), np.uint8), r"(240, 320, 3)"),
        (np.zeros((HEIGHT, WIDTH), np.uint8), r"(480, 640) uint8"),
        ("not an image", "got str"),
        (np.zeros((HEIGHT, WIDTH, 3), np.uint8), "saw 0 of the board's 4 markers"),
    ],
    ids=["none", "float", "wrong-size", "gray", "string", "all-black"],
)
def test_a_bad_frame_is_not_seen_and_says_why(frame, reason):
    tracker = BallTracker.for_board("open", CameraCalibration.from_fovy(45.0, WIDTH, HEIGHT))
    result = tracker.track(frame)
    assert not result.seen and result.position_board is None
    assert reason in result.reason


def test_noise_frames_never_crash_the_tracker():
    tracker = BallTracker.for_board("walled", CameraCalibration.from_fovy(45.0, WIDTH, HEIGHT))
    rng = np.random.default_rng(0)
    for _ in range(5):
        result = tracker.track(rng.integers(0, 256, size=(HEIGHT, WIDTH, 3), dtype=np.uint8))
        assert not result.seen and result.position_board is None


def test_the_tracker_rejects_bad_arguments_when_built():
    calibration = CameraCalibration.from_fovy(45.0, WIDTH, HEIGHT)
    layout = board_layout("open")
    with pytest.raises(ValueError, match="ball_radius must be > 0"):
        BallTracker(calibration, layout, 0.0)
    with pytest.raises(ValueError, match=r"min_markers must be in \[1, 4\]"):
        BallTracker(calibration, layout, 0.02, min_markers=5)


def test_tracking_a_frame_again_gives_the_same_answer(scene):
    # How long a frame takes is the bench's tracker_frame_ms (target 3 ms), not asserted here:
    # a test's wall-clock bound fails on a loaded machine.
    board, env, camera, tracker = scene
    stage(env, np.radians([4.0, -7.0]), np.array([0.1, -0.05]))
    frame = camera.read()
    first = tracker.track(frame)
    assert first.seen
    for _ in range(5):
        again = tracker.track(frame)
        assert again.seen and again.n_markers == first.n_markers
        np.testing.assert_array_equal(again.position_board, first.position_board)


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_bench_reports_tracker_time_and_error():
    figures = bench_tracker(frames_per_board=2, shadows=False, loaded_seconds=1.0)
    assert set(figures) == {"tracker_frame_ms", "tracker_error_mm", "tracker_hz_loaded"}
    assert all(isinstance(figures[key], float) and figures[key] > 0 for key in ("tracker_frame_ms", "tracker_hz_loaded")), figures
    assert figures["tracker_error_mm"] <= 3.0, figures  # accuracy, not time: the same on any load


# -- the tracker's process ----------------------------------------------------------------


def _rendered_views(board: str, n: int) -> tuple[list[np.ndarray], list[np.ndarray], CameraCalibration]:
    frames, truths, camera = [], [], None
    for env, xy in random_views(board, n, seed=2):
        camera = camera or SimCamera(env.physics)
        frames.append(camera.read())
        truths.append(xy)
    calibration = camera.calibration()
    camera.close()
    return frames, truths, calibration


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_tracker_process_hands_the_newest_frames_ball_once():
    import functools

    from twin.bench.camera import PacedFrames
    from twin.camera.tracker_process import TrackerProcess

    frames, truths, calibration = _rendered_views("walled", 1)
    with TrackerProcess(functools.partial(PacedFrames, frames, 30.0), "walled", calibration) as tracker:
        tracker.wait_ready()
        assert tracker.wait_new(frames=3)
        result = tracker.take()
        assert result.seen and np.linalg.norm(result.position_board - truths[0]) < 0.003
        assert tracker.take() is None, "a result is handed once; none is new yet"
        assert tracker.wait_new() and tracker.take() is not None


class _Broken:
    """A frame source that fails to open, as a camera that is not there."""

    def __call__(self):
        raise CameraError("Cannot open camera device 7; is it connected?")


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_tracker_process_whose_camera_does_not_open_says_why_in_one_line():
    from twin.camera.tracker_process import TrackerProcess

    calibration = CameraCalibration.from_fovy(45.0, 640, 480)
    with TrackerProcess(_Broken(), "walled", calibration) as tracker:
        with pytest.raises(CameraError) as info:
            tracker.wait_ready(timeout=30.0)
    message = str(info.value)
    assert len(message.splitlines()) == 1
    assert message == "the camera did not open: CameraError: Cannot open camera device 7; is it connected?"


# -- calibration ------------------------------------------------------------------------


def test_a_calibration_round_trips_through_its_file(tmp_path):
    calibration = CameraCalibration(
        np.array([[600.0, 0, 321.0], [0, 602.0, 238.0], [0, 0, 1]]),
        np.array([0.1, -0.02, 0.001, 0.0, 0.0]),
        (640, 480),
        0.2,
    )
    path = calibration.save(tmp_path / "camera.json")
    loaded = CameraCalibration.load(path)
    np.testing.assert_array_equal(loaded.camera_matrix, calibration.camera_matrix)
    np.testing.assert_array_equal(loaded.dist_coeffs, calibration.dist_coeffs)
    assert loaded.image_size == (640, 480) and loaded.rms_px == 0.2
    assert not list(tmp_path.glob("*.tmp"))


def good_calibration_json() -> dict:
    return CameraCalibration.from_fovy(45.0, WIDTH, HEIGHT).to_json()


def without(key: str) -> dict:
    return {k: v for k, v in good_calibration_json().items() if k != key}


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "does not exist; give the JSON file `twin calibrate-camera` wrote"),
        ("{not json", "is not valid JSON"),
        (json.dumps({"format": "something else"}), "is not a camera calibration"),
        (json.dumps({**good_calibration_json(), "version": 7}), "has version 7"),
        (json.dumps({**good_calibration_json(), "dist_coeffs": None}), "dist_coeffs must be"),
        (json.dumps(without("dist_coeffs")), "lacks dist_coeffs"),
        (json.dumps({**good_calibration_json(), "camera_matrix": [[1, 0], [0, 1]]}), "finite 3x3 matrix"),
        (json.dumps({**good_calibration_json(), "dist_coeffs": [0, 0, 0]}), "4, 5, 8, 12 or 14"),
        (json.dumps({**good_calibration_json(), "image_size": [640, -1]}), "image_size must be"),
        (json.dumps({**good_calibration_json(), "camera_matrix": "big"}), "wrong type"),
    ],
    ids=[
        "missing", "not-json", "other-format", "version", "null-dist", "no-dist", "matrix-shape",
        "dist-count", "size", "type",
    ],
)
def test_a_bad_calibration_file_gives_one_clear_error_naming_the_file(tmp_path, content, message):
    path = tmp_path / "camera.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(CalibrationError, match=message) as info:
        CameraCalibration.load(path)
    assert str(path) in str(info.value)


def test_the_ideal_intrinsics_follow_mujocos_fovy():
    calibration = CameraCalibration.from_fovy(45.0, WIDTH, HEIGHT)
    f = (HEIGHT / 2) / np.tan(np.radians(45.0) / 2)
    np.testing.assert_allclose(calibration.camera_matrix, [[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]])


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_calibrate_camera_on_sim_writes_a_file_whose_focal_length_is_fovys(tmp_path, capsys):
    out = tmp_path / "camera.json"
    assert main(["calibrate-camera", "--source", "sim", "--out", str(out), "--views", "8"]) == 0
    calibration = CameraCalibration.load(out)
    model, _ = load_model("open")
    expected = CameraCalibration.from_fovy(float(model.cam_fovy[model.camera("overhead").id]), WIDTH, HEIGHT)
    np.testing.assert_allclose(calibration.focal_px, expected.focal_px, rtol=0.01)
    np.testing.assert_allclose(calibration.camera_matrix[:2, 2], [319.5, 239.5], atol=3.0)
    assert calibration.image_size == (WIDTH, HEIGHT) and calibration.rms_px < 0.5
    assert "the camera's fovy implies f" in capsys.readouterr().out


def test_calibration_needs_frames_that_show_the_target():
    blank = [np.full((HEIGHT, WIDTH, 3), 200, np.uint8)] * 3
    with pytest.raises(CalibrationError, match="Only 0 of 3 frames show the ChArUco target"):
        calibrate(blank, CharucoTarget())


def test_calibrate_camera_rejects_a_camera_the_twin_does_not_have(tmp_path, capsys):
    out = str(tmp_path / "c.json")
    assert main(["calibrate-camera", "--source", "sim", "--camera", "ceiling", "--out", out]) == 2
    assert "Unknown camera 'ceiling'. Valid cameras: overhead, perspective" in capsys.readouterr().err


# -- sources ----------------------------------------------------------------------------


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_video_file_of_rendered_frames_plays_back_and_tracks(scene, tmp_path, capsys):
    board, env, camera, tracker = scene
    path = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (WIDTH, HEIGHT))
    truth = []
    for x in (-0.08, 0.0, 0.08):
        stage(env, np.radians([3.0, -3.0]), np.array([x, 0.02]))
        writer.write(camera.read())
        truth.append(np.array([x, 0.02]))
    writer.release()
    with VideoSource(path) as video:
        frames = [video.read() for _ in range(4)]
    assert frames[3] is None
    for frame, xy in zip(frames[:3], truth):
        assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
        result = tracker.track(frame)
        assert result.seen and np.linalg.norm(result.position_board - xy) < 3e-3, result
    # A video of the board is no calibration target: the command says so and fails.
    out = str(tmp_path / "c.json")
    assert main(["calibrate-camera", "--source", str(path), "--out", out, "--stride", "1"]) == 2
    assert "Only 0 of 3 frames show the ChArUco target" in capsys.readouterr().err


def test_an_unopenable_source_gives_a_clear_error(tmp_path):
    with pytest.raises(CameraError, match="Video file .*missing.avi' does not exist"):
        VideoSource(tmp_path / "missing.avi")
    junk = tmp_path / "junk.avi"
    junk.write_text("not a video")
    with pytest.raises(CameraError, match="Cannot open video file .*junk.avi.*decode"):
        VideoSource(junk)
    with pytest.raises(CameraError, match="Cannot open camera device 99"):
        VideoSource(99)


def test_a_source_spec_is_sim_a_device_index_or_a_path():
    assert parse_source("sim") == "sim"
    assert parse_source("2") == 2
    assert str(parse_source("clip.mp4")) == "clip.mp4"
    with pytest.raises(CameraError, match="needs its physics"):
        open_source("sim")


def test_the_sim_camera_rejects_an_unknown_camera_and_an_oversized_frame():
    env = twin.load("open", seed=0)
    with pytest.raises(UnknownNameError, match="Valid cameras: overhead, perspective"):
        SimCamera(env.physics, camera="ceiling")
    with pytest.raises(CameraError, match="does not fit the model's 640x480 offscreen buffer"):
        SimCamera(env.physics, width=1280, height=720)


def test_the_sim_camera_shows_the_physics_as_it_is_now(scene):
    board, env, camera, tracker = scene
    stage(env, np.zeros(2), np.array([-0.1, 0.0]))
    first = tracker.track(camera.read()).position_board
    stage(env, np.zeros(2), np.array([0.1, 0.0]))
    second = tracker.track(camera.read()).position_board
    assert second[0] - first[0] == pytest.approx(0.2, abs=2e-3)
    closed = SimCamera(env.physics)
    closed.close()
    assert closed.read() is None
