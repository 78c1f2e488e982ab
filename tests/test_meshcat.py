"""The meshcat viewer draws the model once, streams poses beside the loop, never blocks it."""

from __future__ import annotations

import io
import logging
import os
import signal
import socket
import time

import meshcat.geometry as g
import mujoco
import numpy as np
import pytest
from PIL import Image

import twin
import twin.viewer.hud
import twin.viewer.overlays
import twin.viewer.streamer
from cli.main import main
from robots.pacing import FakeClock, Pacer
from twin.run import run_episode
from twin.scene import load_model
from twin.viewer import (
    MeshcatConnection,
    MeshcatViewer,
    Scene,
    ViewerError,
    check_zmq_url,
)
from twin.viewer.overlays import reward_texture_png
from twin.viewer.scene import capsule_mesh

SHAPES_XML = """
<mujoco>
  <asset>
    <material name="blue" rgba="0 0 1 0.5"/>
    <mesh name="tetra" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
  </asset>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 0.1" rgba="0.2 0.2 0.2 1"/>
    <body name="thing" pos="0 0 1">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.2 0.3" rgba="1 0 0 1"/>
      <geom name="ball" type="sphere" size="0.05" pos="0 0 0.5" material="blue"/>
      <geom name="pill" type="capsule" size="0.02 0.1"/>
      <geom name="can" type="cylinder" size="0.03 0.2"/>
      <geom name="egg" type="ellipsoid" size="0.1 0.2 0.3"/>
      <geom name="tetra" type="mesh" mesh="tetra"/>
      <geom name="collision" type="box" size="1 1 1" group="3"/>
      <geom name="invisible" type="sphere" size="1" rgba="1 1 1 0"/>
    </body>
  </worldbody>
</mujoco>
"""


def shapes_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(SHAPES_XML)


def matrix(command: dict) -> np.ndarray:
    """The 4x4 matrix of a set_transform command (16 column-major numbers either way)."""
    m = command["matrix"]
    values = np.frombuffer(m.data, "<f8") if hasattr(m, "data") else np.asarray(m, dtype=float)
    return values.reshape(4, 4).T


def last_transform(commands: list[dict], path: str) -> np.ndarray:
    found = [c for c in commands if c["type"] == "set_transform" and c["path"] == path]
    assert found, f"no set_transform for {path}"
    return matrix(found[-1])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- the scene ------------------------------------------------------------------------


def test_each_visual_geom_becomes_its_shape_with_its_colour():
    scene = Scene(shapes_model())
    by_name = {s.path.rsplit("/", 1)[1]: s for s in scene.shapes}
    assert set(by_name) == {"ground", "box", "ball", "pill", "can", "egg", "tetra"}
    assert isinstance(by_name["box"].geometry, g.Box) and list(by_name["box"].geometry.lengths) == [0.2, 0.4, 0.6]
    assert by_name["box"].material.color == 0xFF0000
    assert isinstance(by_name["ball"].geometry, g.Sphere) and by_name["ball"].geometry.radius == 0.05
    assert by_name["ball"].material.color == 0x0000FF and by_name["ball"].material.opacity == 0.5
    assert isinstance(by_name["pill"].geometry, g.TriangularMeshGeometry)
    assert isinstance(by_name["can"].geometry, g.Cylinder) and by_name["can"].geometry.height == pytest.approx(0.4)
    assert isinstance(by_name["egg"].geometry, g.Ellipsoid)
    assert isinstance(by_name["tetra"].geometry, g.TriangularMeshGeometry)
    assert len(by_name["tetra"].geometry.vertices) == 4
    assert isinstance(by_name["ground"].geometry, g.Box)  # an infinite plane drawn wide and thin
    assert by_name["ground"].path == "twin/world/ground"


def test_geoms_sit_at_their_body_local_poses_and_cylinders_turn_to_mujoco_z():
    scene = Scene(shapes_model())
    by_name = {s.path.rsplit("/", 1)[1]: s for s in scene.shapes}
    np.testing.assert_allclose(by_name["ball"].T_body_shape[:3, 3], [0, 0, 0.5])
    # three.js cylinders run along y; the shape's y axis must be the geom's z axis.
    np.testing.assert_allclose(by_name["can"].T_body_shape[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def test_only_moving_bodies_get_a_node_and_collision_geoms_are_left_out():
    model, _ = load_model("walled")
    scene = Scene(model)
    names = {p.split("/", 1)[1] for p in scene.body_paths}
    assert {"ball", "board", "human_hand", "mico:link_1", "mico:link_6"} <= names
    assert "world" not in names and "mico:grip" not in names  # the grip body draws nothing
    paths = {s.path for s in scene.shapes}
    assert "twin/ball/ball" in paths and "twin/board/plate" in paths
    assert not any("collision" in p for p in paths)
    ball = next(s for s in scene.shapes if s.path == "twin/ball/ball")
    assert ball.material.color == 0xD91A1A  # rgba 0.85 0.1 0.1


def test_capsule_mesh_lies_on_the_capsule_surface_with_outward_faces():
    radius, half = 0.03, 0.1
    vertices, faces = capsule_mesh(radius, half)
    nearest_on_axis = np.clip(vertices[:, 2], -half, half)
    distance = np.linalg.norm(vertices - np.c_[np.zeros((len(vertices), 2)), nearest_on_axis], axis=1)
    np.testing.assert_allclose(distance, radius, atol=1e-12)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    area = np.linalg.norm(normal, axis=1)
    centroid = (a + b + c) / 3
    outward = centroid - np.c_[np.zeros((len(faces), 2)), np.clip(centroid[:, 2], -half, half)]
    real = area > 1e-12  # the poles' degenerate triangles have no direction
    assert real.sum() > len(faces) / 2
    assert np.all(np.einsum("ij,ij->i", normal[real], outward[real]) > 0)


def test_reward_texture_puts_x_to_the_right_and_y_up():
    values = np.zeros((4, 3))
    values[3, 0] = 1.0  # largest x, smallest y: the bottom-right pixel
    image = np.asarray(Image.open(io.BytesIO(reward_texture_png(values))).convert("RGB"), dtype=float)
    assert image.shape == (3, 4, 3)
    brightness = image.sum(axis=2)
    assert np.unravel_index(np.argmax(brightness), brightness.shape) == (2, 3)


# -- addresses ------------------------------------------------------------------------


@pytest.mark.parametrize("url", ["tcp://127.0.0.1:6000", "tcp://viewer-pc.lab:6001", "tcp://[::1]:6000"])
def test_zmq_urls_of_the_form_tcp_host_port_are_accepted(url):
    assert check_zmq_url(url) == url


@pytest.mark.parametrize("url", ["http://127.0.0.1:7000", "tcp://127.0.0.1", "127.0.0.1:6000", "tcp://h:70000"])
def test_other_addresses_are_refused_naming_the_valid_form(url):
    with pytest.raises(ViewerError, match="tcp://HOST:PORT"):
        check_zmq_url(url)


def test_a_bad_meshcat_url_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--meshcat-url", "localhost:6000"])
    assert exc.value.code == 2
    assert "tcp://HOST:PORT" in capsys.readouterr().err


@pytest.mark.timeout(30)
def test_a_remote_server_s_page_is_given_under_the_host_it_was_reached_at():
    from meshcat.servers.zmqserver import start_zmq_server_as_subprocess

    port = free_port()
    server, _, _ = start_zmq_server_as_subprocess(zmq_url=f"tcp://0.0.0.0:{port}")
    try:
        host = socket.gethostname()
        with MeshcatConnection(f"tcp://{host}:{port}") as remote:
            assert remote.web_url.startswith(f"http://{host}:") and remote.web_url.endswith("/static/")
        with MeshcatConnection(f"tcp://127.0.0.1:{port}") as local:
            assert local.web_url.startswith("http://127.0.0.1:")
    finally:
        server.kill()
        server.wait()


@pytest.mark.timeout(20)
def test_a_server_that_does_not_answer_fails_at_start_with_a_clear_error():
    model, _ = load_model("walled")
    with pytest.raises(ViewerError, match="did not answer within 0.3 s"):
        MeshcatViewer(model, zmq_url=f"tcp://127.0.0.1:{free_port()}", timeout=0.3)


# -- streaming ------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_the_server_holds_the_scene_and_the_last_pose_of_each_body():
    env = twin.load("walled", seed=0, steps=20)
    viewer = MeshcatViewer(env.physics.model.ptr, show_reward=False, show_goal=False)
    try:
        run_episode(env, lambda obs: np.array([0.0, 1.0]), observers=[viewer])
        assert viewer.flush()
        with MeshcatConnection(viewer.connection.zmq_url) as probe:
            commands = probe.scene_commands()
    finally:
        viewer.close()
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/meshcat/{s.path}" for s in viewer.scene.shapes} <= objects
    T_ball = last_transform(commands, "/meshcat/twin/ball")
    np.testing.assert_allclose(T_ball[:3, 3], env.physics.data.ptr.xpos[env.physics.ball_body], atol=1e-12)
    T_board = last_transform(commands, "/meshcat/twin/board")
    np.testing.assert_allclose(T_board[:3, :3].reshape(-1), env.physics.data.ptr.xmat[env.physics.board_body])
    assert viewer.stats.sent >= 1 and viewer.stats.errors == 0


@pytest.mark.timeout(60)
def test_streaming_drops_frames_instead_of_blocking_when_the_server_freezes():
    env = twin.load("walled", seed=0, steps=400)
    viewer = MeshcatViewer(env.physics.model.ptr, timeout=0.5, retry_interval=0.2)
    server = viewer.connection.server
    step_seconds = []

    class Timed:
        def on_reset(self, physics):
            pass

        def on_step(self, physics):
            t0 = time.perf_counter()
            viewer.on_step(physics)
            step_seconds.append(time.perf_counter() - t0)

        def close(self):
            pass

    os.kill(server.pid, signal.SIGSTOP)
    try:
        frozen = run_episode(env, lambda obs: np.array([0.0, 0.5]), observers=[Timed(), Pacer(env.control_timestep() / 10.0)])
        frozen_stats = viewer.stats
    finally:
        os.kill(server.pid, signal.SIGCONT)
    assert frozen.steps == 400  # 2 s of wall time against a 0.5 s timeout
    assert max(step_seconds) < 0.25  # never the 0.5 s an answer may take
    assert frozen_stats.dropped > 300 and frozen_stats.errors >= 1 and not frozen_stats.connected

    sent = viewer.stats.sent
    run_episode(env, lambda obs: np.array([0.0, -0.5]), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
    assert viewer.stats.sent > sent and viewer.stats.connected  # back, with the scene redrawn
    viewer.close()


@pytest.mark.timeout(60)
def test_a_server_that_goes_away_is_logged_once_and_the_run_goes_on(caplog):
    env = twin.load("walled", seed=0, steps=400)
    viewer = MeshcatViewer(env.physics.model.ptr, timeout=0.2, retry_interval=0.1)
    viewer.connection.server.kill()
    viewer.connection.server.wait()
    with caplog.at_level(logging.WARNING, logger="twin.viewer"):
        summary = run_episode(env, lambda obs: np.zeros(2), observers=[viewer, Pacer(env.control_timestep() / 20.0)])
        t0 = time.perf_counter()
        viewer.close()
    assert summary.steps == 400
    assert time.perf_counter() - t0 < 2.0
    warnings = [r for r in caplog.records if "did not answer" in r.getMessage()]
    assert len(warnings) == 1 and "The run goes on" in warnings[0].getMessage()
    assert viewer.stats.errors >= 2  # it kept retrying, quietly


# -- overlays -------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_the_goal_marker_follows_the_goal_source_and_hides_without_a_goal():
    env = twin.load("walled", seed=0, steps=10)
    goal = {"p": np.array([0.1, -0.05])}
    viewer = MeshcatViewer(env.physics.model.ptr, goal_source=lambda: goal["p"])
    probe = MeshcatConnection(viewer.connection.zmq_url)
    try:
        viewer.set_reward_map(np.random.default_rng(0).random((8, 6)), env.task.info.ball_extent)
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
        assert viewer.flush()
        commands = probe.scene_commands()
        T_goal = last_transform(commands, "/meshcat/twin/board/goal")
        np.testing.assert_allclose(T_goal[:2, 3], [0.1, -0.05])
        visible = [c["value"] for c in commands if c["type"] == "set_property" and c["path"] == "/meshcat/twin/board/goal"]
        assert visible[-1] is True
        reward = [c for c in commands if c["type"] == "set_object" and c["path"] == "/meshcat/twin/board/reward_map"]
        assert reward and reward[-1]["object"]["textures"]

        goal["p"] = None
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
        assert viewer.flush()
        commands = probe.scene_commands()
        visible = [c["value"] for c in commands if c["type"] == "set_property" and c["path"] == "/meshcat/twin/board/goal"]
        assert visible[-1] is False
    finally:
        probe.close()
        viewer.close()


@pytest.mark.timeout(60)
def test_switched_off_overlays_are_never_drawn():
    env = twin.load("walled", seed=0, steps=10)
    viewer = MeshcatViewer(
        env.physics.model.ptr, show_reward=False, show_goal=False, goal_source=lambda: np.array([0.1, 0.1])
    )
    probe = MeshcatConnection(viewer.connection.zmq_url)
    try:
        viewer.set_reward_map(np.ones((4, 4)), env.task.info.ball_extent)
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
        assert viewer.flush()
        paths = {c["path"] for c in probe.scene_commands()}
    finally:
        probe.close()
        viewer.close()
    assert "/meshcat/twin/board/plate" in paths
    assert not any(p.startswith("/meshcat/twin/board/goal") or "reward_map" in p for p in paths)


# -- the command line and the pace ----------------------------------------------------


@pytest.mark.timeout(60)
def test_twin_run_with_meshcat_prints_the_url_and_streams(capsys):
    assert main(["run", "--board", "open", "--steps", "20", "--meshcat", "--view-speed", "0"]) == 0
    out = capsys.readouterr().out
    assert "meshcat: open http://127.0.0.1:" in out and "/static/" in out
    assert "20 steps" in out


def test_the_pacer_holds_the_run_to_the_chosen_speed():
    env = twin.load("open", seed=0, steps=10)  # 0.5 s simulated
    clock = FakeClock()
    run_episode(env, lambda obs: np.zeros(2), observers=[Pacer(env.control_timestep() / 2.0, clock)])
    assert clock.now() == pytest.approx(0.25) and len(clock.slept) == 10


@pytest.mark.timeout(120)
def test_the_bench_reports_the_overhead_and_the_stream_rate():
    from twin.bench.meshcat import bench_meshcat

    figures = bench_meshcat(steps=40, pairs=1)
    assert set(figures) == {"meshcat_overhead", "meshcat_stream_hz", "meshcat_thread_cpu"}
    assert 0.0 <= figures["meshcat_thread_cpu"] < 0.5
    assert 0.3 < figures["meshcat_overhead"] < 3.0
    # The viewer's default is 30 Hz: a loop far faster than that streams at it, not above.
    assert 20.0 < figures["meshcat_stream_hz"] <= 30.5


# -- one subtree, the heads-up line, the trail, the grip arrow ------------------------


def paths_of(commands: list[dict], kind: str) -> set[str]:
    return {c["path"] for c in commands if c["type"] == kind}


@pytest.mark.timeout(90)
def test_a_second_scene_on_the_same_server_replaces_the_first_entirely():
    with MeshcatConnection() as server:
        first_env = twin.load("open", seed=0, steps=5)
        first = twin.viewer.board_viewer(first_env, server.zmq_url)
        run_episode(first_env, lambda obs: np.zeros(2), observers=[first])
        assert first.flush()
        first.close()
        assert "/meshcat/twin/board/aruco_4" in paths_of(server.scene_commands(), "set_object")

        second_env = twin.load("walled", seed=0, steps=5)
        second = twin.viewer.board_viewer(second_env, server.zmq_url)
        run_episode(second_env, lambda obs: np.zeros(2), observers=[second])
        assert second.flush()
        second.close()
        objects = paths_of(server.scene_commands(), "set_object")
    walled = {f"/meshcat/{s.path}" for s in second.scene.shapes}
    assert walled <= objects
    leftovers = {p for p in objects if p.startswith("/meshcat/twin/") and p not in walled}
    # What is left besides the walled board's shapes is the second run's own overlays.
    assert all(p.rsplit("/", 1)[-1] in {"goal", "policy_goal", "trail", "shaft", "head"} for p in leftovers), leftovers
    assert not any("aruco_4" in p for p in objects)


@pytest.mark.timeout(60)
def test_the_heads_up_line_trail_and_grip_arrow_show_the_running_episode(monkeypatch):
    monkeypatch.setattr(twin.viewer.streamer, "HUD_HZ", 1000.0)
    texts = []
    hud_text = twin.viewer.hud.hud_text
    monkeypatch.setattr(twin.viewer.streamer, "hud_text", lambda *a: texts.append(hud_text(*a)) or texts[-1])
    env = twin.load("open", seed=0, steps=30)
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, server.zmq_url, overlay_hz=1000.0)
        viewer.set_reward_map(np.tile(np.linspace(0.0, 1.0, 8)[:, None], (1, 4)), env.task.info.ball_extent)
        try:
            run_episode(env, lambda obs: np.array([0.3, -0.2]), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
        finally:
            viewer.close()  # sends the last frame, line and arrow
        commands = server.scene_commands()
    assert texts[-1].startswith("t   1.50 s") and "episode 0" in texts[-1]
    assert "robot +0.30 -0.20" in texts[-1] and "reward +" in texts[-1] and " N" in texts[-1]
    hud = [c for c in commands if c["type"] == "set_object" and c["path"] == twin.viewer.hud.HUD_PATH]
    assert hud and hud[-1]["object"]["textures"]
    trail = [c for c in commands if c["type"] == "set_object" and c["path"] == "/meshcat/twin/board/trail"]
    assert trail and trail[-1]["object"]["object"]["type"] == "Points"
    final = twin.viewer.streamer.env_status(env)()
    T_arrow = last_transform(commands, "/meshcat/twin/grip_force")
    np.testing.assert_allclose(T_arrow[:3, 3], final.p_world_pivot, atol=1e-9)
    np.testing.assert_allclose(T_arrow[:3, 2], final.f_world_grip / np.linalg.norm(final.f_world_grip), atol=1e-9)
    T_head = last_transform(commands, "/meshcat/twin/grip_force/head")
    length = T_head[2, 3] + twin.viewer.overlays.FORCE_HEAD_LENGTH / 2
    assert length == pytest.approx(twin.viewer.overlays.FORCE_SCALE * np.linalg.norm(final.f_world_grip))


def test_the_reward_at_the_ball_is_bilinear_between_cell_centres():
    from twin.viewer.overlays import reward_at

    values = np.array([[0.0, 1.0], [2.0, 3.0]])  # cell centres at x -0.5, 0.5 and y -0.5, 0.5
    extent = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    assert reward_at(values, extent, np.array([-0.5, -0.5])) == pytest.approx(0.0)
    assert reward_at(values, extent, np.array([0.0, 0.0])) == pytest.approx(1.5)
    assert reward_at(values, extent, np.array([0.5, 0.0])) == pytest.approx(2.5)
    assert reward_at(values, extent, np.array([5.0, 5.0])) == pytest.approx(3.0)  # clamped


def test_twin_run_with_a_bad_reward_map_ends_with_one_line(tmp_path, capsys):
    bad = tmp_path / "map.npz"
    np.savez(bad, values=np.ones((4, 4)))
    assert main(["run", "--steps", "2", "--reward-map", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "lacks x_range, y_range" in err
    (tmp_path / "junk.npz").write_text("not a map")
    assert main(["run", "--steps", "2", "--reward-map", str(tmp_path / "junk.npz")]) == 2
    assert "cannot be read as an .npz" in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_twin_run_puts_a_saved_reward_map_under_the_run(tmp_path, capsys, monkeypatch):
    from learning.evl.grid import StateGrid
    from learning.study.session import save_reward_map

    grid = StateGrid.from_extent(twin.load("open").task.info.ball_extent.tolist(), (8, 4))
    path = save_reward_map(tmp_path / "map_0003.npz", grid, np.arange(32.0).reshape(8, 4), "evl", 3)
    drawn = []
    real = twin.viewer.streamer.draw_reward_map
    monkeypatch.setattr(twin.viewer.streamer, "draw_reward_map", lambda vis, v, e: (drawn.append(v), real(vis, v, e)))
    assert main(["run", "--steps", "5", "--meshcat", "--view-speed", "0", "--reward-map", str(path)]) == 0
    assert drawn and np.array_equal(drawn[-1], np.arange(32.0).reshape(8, 4))


def listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.timeout(120)
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_kept_open_page_closes_its_server_on_sigterm_and_sigint(signum):
    import re
    import subprocess
    import sys

    process = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "run", "--steps", "5", "--meshcat", "--view-speed", "0", "--keep-open"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    try:
        lines = []
        while not any("press Ctrl-C to leave" in line for line in lines):
            line = process.stdout.readline()
            assert line, f"twin run ended early: {''.join(lines)} {process.stderr.read()}"
            lines.append(line)
        opened = next(line for line in lines if line.startswith("meshcat: open"))
        web, zmq_port = re.search(r"http://127\.0\.0\.1:(\d+)/.*zmq tcp://127\.0\.0\.1:(\d+)", opened).groups()
        ports = (int(web), int(zmq_port))
        assert all(listening(p) for p in ports)
        assert process.poll() is None  # the run is over, the page stays up
        process.send_signal(signum)
        code = process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert code == (143 if signum == signal.SIGTERM else 0)
    assert not any(listening(p) for p in ports), "a meshcat server still listens"
