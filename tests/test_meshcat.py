"""The meshcat viewer draws the model once, streams poses beside the loop, never blocks it."""

from __future__ import annotations

import io
import logging
import os
import signal
import socket
import time

import meshcat
import meshcat.geometry as g
import mujoco
import numpy as np
import pytest
from PIL import Image
from ports import free_tcp_port

import twin
import twin.viewer.hud
import twin.viewer.overlays
import twin.viewer.painter
import twin.viewer.streamer
from cli.main import main
from robots.pacing import FakeClock, Pacer
from twin.run import run_episode
from twin.scene import load_model
from twin.viewer import (
    MeshcatConnection,
    MeshcatViewer,
    ViewerOptions,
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

    port = free_tcp_port()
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


def reaches(url: str, host: str) -> bool:
    """Whether a TCP connection to ``url``'s port on ``host`` is accepted."""
    import urllib.parse

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.settimeout(2.0)
        return probe.connect_ex((host, urllib.parse.urlsplit(url).port)) == 0


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_local_server_s_page_listens_on_127_0_0_1_only_unless_told():
    # 127.0.0.2 is this machine too, but not the address 127.0.0.1: a page bound to
    # 127.0.0.1 refuses it, one on every interface accepts it.
    with MeshcatConnection() as local:
        assert local.web_url.startswith("http://127.0.0.1:")
        assert reaches(local.web_url, "127.0.0.1") and not reaches(local.web_url, "127.0.0.2")
    with MeshcatConnection(host="0.0.0.0") as everywhere:
        assert reaches(everywhere.web_url, "127.0.0.1") and reaches(everywhere.web_url, "127.0.0.2")


@pytest.mark.parametrize("addr, phrase", [("localhost", "invalid address"), ("10.255.255.254", "no address of this machine")])
def test_a_meshcat_host_that_is_not_an_address_here_is_an_argparse_error(addr, phrase, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--meshcat", "--meshcat-host", addr])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and phrase in err and "0.0.0.0 (every interface)" in err


@pytest.mark.timeout(20)
def test_a_server_that_does_not_answer_fails_at_start_with_a_clear_error():
    model, _ = load_model("walled")
    with pytest.raises(ViewerError, match="did not answer within 0.3 s"):
        MeshcatViewer(model, ViewerOptions(zmq_url=f"tcp://127.0.0.1:{free_tcp_port()}", timeout=0.3))


# -- streaming ------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_the_server_holds_the_scene_and_the_last_pose_of_each_body():
    env = twin.load("walled", seed=0, steps=20)
    viewer = MeshcatViewer(env.physics.model.ptr, ViewerOptions(reward_map=False, goals=False))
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
@pytest.mark.slow
def test_streaming_drops_frames_instead_of_blocking_when_the_server_freezes():
    env = twin.load("walled", seed=0, steps=400)
    viewer = MeshcatViewer(env.physics.model.ptr, ViewerOptions(timeout=0.5, retry_interval=0.2))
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
    assert max(step_seconds) < 0.5  # never waits out the 0.5 s an answer may take
    assert frozen_stats.dropped > 300 and frozen_stats.errors >= 1 and not frozen_stats.connected

    sent = viewer.stats.sent
    run_episode(env, lambda obs: np.array([0.0, -0.5]), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
    assert viewer.stats.sent > sent and viewer.stats.connected  # back, with the scene redrawn
    viewer.close()


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_server_that_goes_away_is_logged_once_and_the_run_goes_on(caplog):
    env = twin.load("walled", seed=0, steps=400)
    viewer = MeshcatViewer(env.physics.model.ptr, ViewerOptions(timeout=0.2, retry_interval=0.1))
    viewer.connection.server.kill()
    viewer.connection.server.wait()
    with caplog.at_level(logging.WARNING, logger="twin.viewer"):
        summary = run_episode(env, lambda obs: np.zeros(2), observers=[viewer, Pacer(env.control_timestep() / 20.0)])
        viewer.close()  # one that waited on the dead server hits the timeout
    assert summary.steps == 400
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
        env.physics.model.ptr, ViewerOptions(reward_map=False, goals=False), goal_source=lambda: np.array([0.1, 0.1])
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
@pytest.mark.slow
def test_the_bench_reports_the_overhead_and_the_stream_rate():
    from twin.bench.meshcat import bench_meshcat

    figures = bench_meshcat(steps=40, pairs=1)
    assert set(figures) == {"meshcat_overhead", "meshcat_stream_hz", "meshcat_thread_cpu"}
    # Wall-clock figures: the bench reports them; a test that bounds them fails on a loaded machine.
    assert all(isinstance(v, float) and np.isfinite(v) for v in figures.values()), figures
    assert figures["meshcat_thread_cpu"] >= 0.0 and figures["meshcat_overhead"] > 0.0
    assert figures["meshcat_stream_hz"] > 0.0, "frames were streamed"


# -- one subtree, the heads-up line, the trail, the grip arrow ------------------------


def paths_of(commands: list[dict], kind: str) -> set[str]:
    return {c["path"] for c in commands if c["type"] == kind}


@pytest.mark.timeout(90)
@pytest.mark.slow
def test_a_second_scene_on_the_same_server_replaces_the_first_entirely():
    with MeshcatConnection() as server:
        first_env = twin.load("open", seed=0, steps=5)
        first = twin.viewer.board_viewer(first_env, ViewerOptions(zmq_url=server.zmq_url))
        run_episode(first_env, lambda obs: np.zeros(2), observers=[first])
        assert first.flush()
        first.close()
        assert "/meshcat/twin/board/aruco_4" in paths_of(server.scene_commands(), "set_object")

        second_env = twin.load("walled", seed=0, steps=5)
        second = twin.viewer.board_viewer(second_env, ViewerOptions(zmq_url=server.zmq_url))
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
@pytest.mark.slow
def test_the_heads_up_line_trail_and_grip_arrow_show_the_running_episode(monkeypatch):
    monkeypatch.setattr(twin.viewer.painter, "HUD_HZ", 1000.0)
    texts = []
    hud_text = twin.viewer.hud.hud_text
    monkeypatch.setattr(twin.viewer.painter, "hud_text", lambda *a: texts.append(hud_text(*a)) or texts[-1])
    env = twin.load("open", seed=0, steps=30)
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, ViewerOptions(zmq_url=server.zmq_url, overlay_hz=1000.0))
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
    expected = twin.viewer.overlays.FORCE_SCALE * np.linalg.norm(final.f_world_grip)
    assert length == pytest.approx(min(expected, twin.viewer.overlays.FORCE_MAX_LENGTH))


def test_the_reward_at_the_ball_is_bilinear_between_cell_centres():
    from twin.viewer.overlays import reward_at

    values = np.array([[0.0, 1.0], [2.0, 3.0]])  # cell centres at x -0.5, 0.5 and y -0.5, 0.5
    extent = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    assert reward_at(values, extent, np.array([-0.5, -0.5])) == pytest.approx(0.0)
    assert reward_at(values, extent, np.array([0.0, 0.0])) == pytest.approx(1.5)
    assert reward_at(values, extent, np.array([0.5, 0.0])) == pytest.approx(2.5)
    assert reward_at(values, extent, np.array([5.0, 5.0])) == pytest.approx(3.0)  # clamped


@pytest.mark.slow
def test_twin_run_with_a_bad_reward_map_ends_with_one_line(tmp_path, capsys):
    bad = tmp_path / "map.npz"
    np.savez(bad, values=np.ones((4, 4)))
    assert main(["run", "--steps", "2", "--reward-map", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "lacks x_range, y_range" in err
    (tmp_path / "junk.npz").write_text("not a map")
    assert main(["run", "--steps", "2", "--reward-map", str(tmp_path / "junk.npz")]) == 2
    assert "is not a readable .npz file (File is not a zip file)" in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_twin_run_puts_a_saved_reward_map_under_the_run(tmp_path, capsys, monkeypatch):
    from learning.evl.grid import StateGrid
    from learning.study.session import save_reward_map

    grid = StateGrid.from_extent(twin.load("open").task.info.ball_extent.tolist(), (8, 4))
    path = save_reward_map(tmp_path / "map_0003.npz", grid, np.arange(32.0).reshape(8, 4), "evl", 3)
    drawn = []
    real = twin.viewer.painter.draw_reward_map
    monkeypatch.setattr(twin.viewer.painter, "draw_reward_map", lambda vis, v, e: (drawn.append(v), real(vis, v, e)))
    assert main(["run", "--steps", "5", "--meshcat", "--view-speed", "0", "--reward-map", str(path)]) == 0
    assert drawn and np.array_equal(drawn[-1], np.arange(32.0).reshape(8, 4))


def meshcat_ports_once(process, wanted: str) -> tuple[int, int]:
    """Reads a `twin run --meshcat` process's output up to a line with ``wanted``; returns
    the (web, zmq) ports its "meshcat: open" line names."""
    import re

    lines: list[str] = []
    while not any(wanted in line for line in lines):
        line = process.stdout.readline()
        assert line, f"twin run ended early: {''.join(lines)} {process.stderr.read()}"
        lines.append(line)
    opened = next(line for line in lines if line.startswith("meshcat: open"))
    web, zmq_port = re.search(r"http://127\.0\.0\.1:(\d+)/.*zmq tcp://127\.0\.0\.1:(\d+)", opened).groups()
    return int(web), int(zmq_port)


@pytest.fixture
def hud_texts(monkeypatch) -> list[str]:
    """Every heads-up line the viewers draw from now on, in order."""
    texts: list[str] = []
    hud_text = twin.viewer.hud.hud_text
    monkeypatch.setattr(twin.viewer.painter, "hud_text", lambda *a: texts.append(hud_text(*a)) or texts[-1])
    return texts


def listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.timeout(120)
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.slow
def test_a_kept_open_page_closes_its_server_on_sigterm_and_sigint(signum):
    import subprocess
    import sys

    process = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "run", "--steps", "5", "--meshcat", "--view-speed", "0", "--keep-open"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    try:
        ports = meshcat_ports_once(process, "press Ctrl-C to leave")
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


def gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie not yet reaped by init counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def server_pids_of(pid: int) -> list[int]:
    """Pids of the twin's meshcat servers started by process ``pid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    argv = f.read().split(b"\0")
            except OSError:
                continue
            if any(a.endswith(b"twin/viewer/server.py") for a in argv) and str(pid).encode() in argv:
                found.append(int(entry))
    return found


@pytest.mark.timeout(120)
@pytest.mark.parametrize("keep_open", [False, True], ids=["while-running", "kept-open"])
@pytest.mark.slow
def test_sigkill_of_the_run_takes_its_meshcat_server_and_both_ports_with_it(keep_open):
    import subprocess
    import sys

    # Paced at real time, 2000 steps run for 40 s: the kill lands while the run streams.
    command = [sys.executable, "-m", "cli.main", "run", "--steps", "2000" if not keep_open else "5", "--meshcat"]
    command += ["--view-speed", "1"] if not keep_open else ["--view-speed", "0", "--keep-open"]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    try:
        ports = meshcat_ports_once(process, "press Ctrl-C to leave" if keep_open else "meshcat: open")
        servers = server_pids_of(process.pid)
        assert len(servers) == 1 and all(listening(p) for p in ports)
        process.kill()  # SIGKILL: the run gets no chance to close anything
        assert process.wait(timeout=10) == -signal.SIGKILL
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    deadline = time.monotonic() + 10.0
    while not (gone(servers[0]) and not any(listening(p) for p in ports)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert gone(servers[0]), "the meshcat server outlived its run"
    assert not any(listening(p) for p in ports), "a meshcat port still listens"


# -- what the physics touches ----------------------------------------------------------


def test_show_collision_draws_every_contact_geom_as_a_wireframe_over_the_visual_meshes():
    from twin.viewer.contacts import is_collision_geom

    model, _ = load_model("walled")
    plain = Scene(model)
    scene = Scene(model, collision=True)
    wire = {s.path: s for s in scene.shapes if "/collision:" in s.path}
    assert not any("/collision:" in s.path for s in plain.shapes)
    assert {"/".join(["twin/mico:link_6", "collision:mico:hand_collision"]), "twin/board/collision:wall_neg_y",
            "twin/ball/collision:ball"} <= set(wire)
    colliding = [g for g in range(model.ngeom) if is_collision_geom(model, g) and model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    assert len(wire) == len(colliding)
    assert all(s.material.wireframe for s in wire.values())
    hand = wire["twin/mico:link_6/collision:mico:hand_collision"]
    assert isinstance(hand.geometry, g.Box) and hand.T_body_shape[2, 3] == pytest.approx(-0.06)


def float32s(ext) -> np.ndarray:
    return np.frombuffer(ext.data, "<f4").reshape(-1, 3)


@pytest.mark.timeout(60)
def test_contacts_show_the_ball_s_point_on_the_board_and_its_weight_as_a_bar_sized_to_the_board():
    from twin.viewer.contacts import CONTACT_WEIGHT_SHARE, ContactSizes

    env = twin.load("walled", seed=0, steps=20)
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, ViewerOptions(zmq_url=server.zmq_url, overlay_hz=1000.0, contacts=True))
        try:
            run_episode(env, lambda obs: np.zeros(2), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
            assert viewer.flush()
        finally:
            viewer.close()
        commands = server.scene_commands()
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    points = objects["/meshcat/twin/contacts/points"]
    p_world_points = float32s(points["geometries"][0]["data"]["attributes"]["position"]["array"])
    bars = float32s(objects["/meshcat/twin/contacts/forces"]["geometries"][0]["data"]["attributes"]["position"]["array"])
    ball = env.physics.named.data.xpos["ball"]
    radius = env.physics.named.model.geom_size["ball"][0]
    under_ball = np.linalg.norm(p_world_points - (ball - [0, 0, radius]), axis=1)
    assert under_ball.min() < 0.01, "no contact point under the ball"  # read a step or two before the end
    # Each bar is 8 corners: a square at its start, one at its end.
    corners = bars.reshape(-1, 8, 3)
    start, end = corners[:, :4].mean(axis=1), corners[:, 4:].mean(axis=1)
    k = int(np.argmin(np.linalg.norm(start - (ball - [0, 0, radius]), axis=1)))
    segment = end[k] - start[k]
    sizes = ContactSizes.of_board(env.physics.model.ptr)
    assert 0.25 <= sizes.max_length <= 0.35  # the board's half-width: its plate and rim
    # The ball's weight reads as a share of the board's half-width, whatever the ball weighs.
    assert np.linalg.norm(segment) == pytest.approx(CONTACT_WEIGHT_SHARE * sizes.max_length, rel=0.1)
    assert segment[2] / np.linalg.norm(segment) > 0.95, "the board's push on the ball points up"
    assert points["materials"][0]["size"] == pytest.approx(sizes.point_size)
    assert sizes.point_size > 0.015  # a dot a twelfth of the half-width, not a speck
    width = np.linalg.norm(corners[k, 0] - corners[k, 1])
    assert width == pytest.approx(sizes.bar_width, rel=1e-3)
    assert sizes.bar_width > 0.004  # a bar, not a 1 px line


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_contacts_are_never_read_with_contacts_off(monkeypatch):
    reads = []
    real = twin.viewer.streamer.read_contacts
    monkeypatch.setattr(twin.viewer.streamer, "read_contacts", lambda *a: reads.append(1) or real(*a))
    env = twin.load("walled", seed=0, steps=20)
    viewer = twin.viewer.board_viewer(env, ViewerOptions(overlay_hz=1000.0))
    try:
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
        assert viewer.flush()
    finally:
        viewer.close()
    assert reads == []


def test_the_grip_arrow_is_1_cm_per_newton_up_to_its_cap():
    from twin.viewer.overlays import FORCE_HEAD_LENGTH, FORCE_MAX_LENGTH, FORCE_SCALE, force_arrow_transforms

    def length(newtons: float) -> float:
        head = force_arrow_transforms(np.zeros(3), np.array([0.0, 0.0, newtons]))["head"]
        return head[2, 3] + FORCE_HEAD_LENGTH / 2

    assert length(6.0) == pytest.approx(6.0 * FORCE_SCALE)
    assert length(140.0) == pytest.approx(FORCE_MAX_LENGTH) == length(1e4)
    assert FORCE_MAX_LENGTH < 0.3  # inside the view of the grip


@pytest.mark.timeout(60)
def test_the_board_from_above_and_the_arm_from_the_side_are_views_the_page_can_switch_to():
    from twin.viewer.scene import VIEW_OFFSETS, camera_frame

    env = twin.load("walled", seed=0, steps=5)
    with MeshcatConnection() as server:
        options = ViewerOptions(zmq_url=server.zmq_url, view="top")
        viewer = twin.viewer.board_viewer(env, options)
        viewer.close()
        commands = server.scene_commands()
    views = {name: last_transform(commands, f"/meshcat/twin/views/{name}")[:3, 3] for name in ("perspective", "top", "side")}
    np.testing.assert_allclose(views["top"], camera_frame(VIEW_OFFSETS["top"]))
    assert views["top"][1] > 1.0, "the top view looks down from above the board"
    assert views["side"][0] > 1.0 and abs(views["side"][1]) < 0.3, "the side view is level, from +x"
    position = [c for c in commands if c["type"] == "set_property" and c["property"] == "position"
                and c["path"] == "/Cameras/default/rotated/<object>"]
    np.testing.assert_allclose(position[-1]["value"], views["top"])  # the start view asked for


def test_the_participant_s_page_looks_from_the_person_s_edge_close_to_the_board():
    from twin.viewer.scene import camera_frame

    env = twin.load("walled", seed=0, steps=5)
    info = env.task.info
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, ViewerOptions.participant(zmq_url=server.zmq_url))
        viewer.close()
        commands = server.scene_commands()
    offsets = viewer.scene.view_offsets()
    person = offsets["person"]
    # The person holds the board's +y edge (the robot the -y one); the board is level at rest.
    assert info.p_board_human_grip[1] > 0 > info.p_board_robot_grip[1]
    assert person[1] > 0 and abs(person[0]) < 0.1 * person[1], "not from the person's edge"
    assert np.linalg.norm(person) < 0.8 < np.linalg.norm(offsets["perspective"]), "no nearer than the start view"
    assert 0.0 < person[2] < np.linalg.norm(person[:2]) * 1.2, "from above the board, not from overhead"
    position = [c for c in commands if c["type"] == "set_property" and c["property"] == "position"
                and c["path"] == "/Cameras/default/rotated/<object>"]
    np.testing.assert_allclose(position[-1]["value"], camera_frame(person))  # where the page starts
    views = {c["path"] for c in commands if c["type"] == "set_transform" and "/views/" in c["path"]}
    assert {f"/meshcat/twin/views/{v}" for v in ("perspective", "top", "side", "person")} <= views


def test_the_ready_screen_shows_the_reset_scene_before_the_first_step():
    env = twin.load("walled", seed=3, steps=5)
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, ViewerOptions.participant(zmq_url=server.zmq_url))
        try:
            env.reset()
            viewer.show_start(env.physics)
            assert viewer.flush()
            commands = server.scene_commands()
            assert viewer.stats.sent == 1
        finally:
            viewer.close()
    shift = np.eye(4)
    shift[:3, 3] = -viewer.scene._view()[0]  # the scene's root puts the view's target at meshcat's origin
    for body in ("ball", "board"):
        T = last_transform(commands, f"/meshcat/twin/{body}")
        np.testing.assert_allclose(T[:3, 3], env.physics.named.data.xpos[body], atol=1e-9)
    assert viewer._episode == 0, "the ready screen starts no episode"


def test_the_page_gives_the_countdown_the_prompt_and_a_note_lines_of_their_own():
    from twin.realtime.episode_status import DONE_KEYS, KEEP_KEYS, READY_KEYS, RERECORD_KEYS, EpisodeStatus
    from twin.viewer.page_status import page_lines

    assert page_lines(EpisodeStatus("episode", 2, 3, seconds_left=7.2).text()) == ["episode 2 of 3", "7 s left", DONE_KEYS, RERECORD_KEYS]
    assert page_lines(EpisodeStatus("ready", 1, 3).text()) == ["episode 1 of 3", READY_KEYS]
    assert page_lines(EpisodeStatus("keep", 2, 3).text()) == ["the input was lost in episode 2 of 3", KEEP_KEYS]
    assert page_lines(EpisodeStatus("validation", 0, 3, seconds_left=3, note="input lost: the hand holds").text()) == [
        "validation episode", "3 s left", RERECORD_KEYS, "input lost: the hand holds"]
    assert page_lines("Episode 1 of 3\nThe robot is learning") == ["Episode 1 of 3", "The robot is learning"]


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_the_heads_up_line_ends_at_the_episode_s_last_time_before_the_viewer_closes(hud_texts):
    texts = hud_texts
    env = twin.load("open", seed=0, steps=30)
    viewer = twin.viewer.board_viewer(env, ViewerOptions())  # the line at its own 1 Hz
    try:
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer, Pacer(env.control_timestep() / 10.0)])
        assert viewer.flush()
        seen = list(texts)
    finally:
        viewer.close()
    assert seen[-1].startswith("t   1.50 s"), seen


def test_the_heads_up_line_fits_a_narrow_window_in_three_lines_none_cut():
    from PIL import Image, ImageDraw

    from twin.viewer.hud import HUD_DISTANCE, HUD_PIXELS, HUD_TOP, HUD_WIDTH, _font, hud_lines

    status = twin.viewer.hud.Status(
        t=123.45, p_board_ball=np.array([-0.271, -0.169]), human_command=np.array([-1.0, -1.0]),
        robot_command=np.array([-1.0, -1.0]), p_world_pivot=np.zeros(3), f_world_grip=np.array([0.0, 0.0, -142.3]),
    )
    lines = hud_lines(twin.viewer.hud.hud_text(status, 1234, -999.9))
    assert len(lines) == 3 and lines[0].startswith("t 123.45 s") and lines[2].endswith("grip 142.3 N")
    draw = ImageDraw.Draw(Image.new("L", HUD_PIXELS))
    assert max(draw.textlength(line, font=_font()) for line in lines) <= HUD_PIXELS[0] - 24, "a line is cut"
    half_height = HUD_DISTANCE * np.tan(np.deg2rad(45.0) / 2)  # the board view's 45 deg
    assert HUD_WIDTH / 2 <= 0.65 * half_height, "wider than a window of aspect 0.65"
    assert HUD_TOP + HUD_WIDTH * HUD_PIXELS[1] / HUD_PIXELS[0] / 2 <= half_height, "above the view's top"


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_the_reward_map_is_opaque_viridis_from_its_minimum_to_its_maximum_with_a_colour_bar_of_that_range(monkeypatch):
    import base64
    import re

    import matplotlib

    from twin.viewer.colorbar import COLORBAR_PATH, range_text

    bars = []
    real = twin.viewer.painter.draw_colorbar
    monkeypatch.setattr(twin.viewer.painter, "draw_colorbar", lambda vis, *a: (bars.append(a), real(vis, *a)))
    env = twin.load("walled", seed=0, steps=5)
    values = np.linspace(-9.9, 902.0, 32).reshape(8, 4)
    with MeshcatConnection() as server:
        viewer = twin.viewer.board_viewer(env, ViewerOptions(zmq_url=server.zmq_url))
        viewer.set_reward_map(values, env.task.info.ball_extent, label="reward the learner sees (log rescale)")
        assert viewer.flush()
        viewer.close()
        commands = server.scene_commands()
    assert bars[-1] == (-9.9, 902.0, "reward the learner sees (log rescale)", "viridis")
    assert (range_text(-9.9), range_text(902.0), range_text(1.0)) == ("-9.90", "902", "1.00")
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    reward_material = objects["/meshcat/twin/board/reward_map"]["materials"][0]
    assert reward_material["opacity"] == 1.0 and not reward_material["transparent"]
    url = objects[COLORBAR_PATH]["images"][0]["url"]
    bar = np.asarray(Image.open(io.BytesIO(base64.b64decode(re.sub(r"^data:image/png;base64,", "", url)))).convert("RGB"))
    row = bar[20].astype(int)
    viridis = matplotlib.colormaps["viridis"]
    np.testing.assert_allclose(row[13], np.array(viridis(0.0)[:3]) * 255, atol=3)
    np.testing.assert_allclose(row[-14], np.array(viridis(1.0)[:3]) * 255, atol=3)


def test_the_heads_up_line_gives_the_reward_with_the_map_s_range():
    status = twin.viewer.hud.Status(
        t=1.0, p_board_ball=np.zeros(2), human_command=np.zeros(2), robot_command=np.zeros(2),
        p_world_pivot=np.zeros(3), f_world_grip=np.array([0.0, 0.0, 5.0]),
    )
    assert "reward +0.73 of 0.00 to 1.00" in twin.viewer.hud.hud_text(status, 0, 0.734, (0.0, 1.0))
    assert "reward +244.6 of -9.90 to 902" in twin.viewer.hud.hud_text(status, 0, 244.6, (-9.9, 902.0))


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_resets_without_a_step_between_them_do_not_number_an_episode(hud_texts):
    texts = hud_texts
    env = twin.load("open", seed=0, steps=5)
    viewer = twin.viewer.board_viewer(env, ViewerOptions())
    try:
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
        env.reset()
        viewer.on_reset(env.physics)  # a learner's reset that no step follows
        run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
        assert viewer.flush()
    finally:
        viewer.close()
    assert "episode 1" in texts[-1], texts[-1]


@pytest.mark.slow
def test_a_server_started_here_takes_a_frame_s_commands_as_one_request_and_keeps_each():
    import meshcat.transformations as tf

    from twin.viewer.server import BATCH, pack_batch, unpack_batch

    frames = [[b"set_transform", b"/meshcat/a", b"x" * 7], [b"delete", b"/meshcat/b", b""]]
    assert unpack_batch(pack_batch(frames)) == frames
    with MeshcatConnection() as server:
        vis = meshcat.Visualizer(window=server)
        exchanges = []
        real = server._exchange
        server._exchange = lambda requests: exchanges.append(len(requests)) or real(requests)
        with server.batch():
            for k in range(12):
                vis[f"twin/body_{k}"].set_transform(tf.translation_matrix([k, 0, 0]))
        assert exchanges == [1], "one request for the batch"
        held = {c["path"] for c in server.scene_commands() if c["type"] == "set_transform"}
        assert {f"/meshcat/twin/body_{k}" for k in range(12)} <= held
        with pytest.raises(ViewerError, match="refused a batch"):
            with server.batch():
                server.send_packed("url", "/meshcat/x", b"")  # no drawing command
                server.send_packed("url", "/meshcat/y", b"")
        assert BATCH not in {c["type"].encode() for c in server.scene_commands()}
