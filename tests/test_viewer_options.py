"""One ViewerOptions says what a page shows and where; the participant's page hides the robot's mind."""

from __future__ import annotations

import socket

import numpy as np
import pytest

import twin
from cli.main import main
from twin.run import run_episode
from twin.viewer import MeshcatConnection, ViewerError, ViewerOptions, board_viewer, preset
from twin.viewer.server import public_address


def drawn_paths(connection: MeshcatConnection) -> set[str]:
    return {c["path"] for c in connection.scene_commands() if c["type"] == "set_object"}


def reachable(host: str, port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(1.0)
        return probe.connect_ex((host, port)) == 0


def test_the_participant_page_shows_board_ball_arm_hand_and_status_but_nothing_the_robot_learns():
    env = twin.load("open", seed=0, steps=20)
    with MeshcatConnection() as server:
        viewer = board_viewer(env, ViewerOptions.participant(zmq_url=server.zmq_url))
        try:
            viewer.set_reward_map(np.ones((4, 4)), env.task.info.ball_extent)
            viewer.set_policy_goal(np.array([0.05, 0.0]))
            viewer.set_goal(np.array([0.0, 0.05]))
            viewer.show_status("Episode 1 of 3\nThe robot is learning", progress=0.4)
            run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
            assert viewer.flush()
            paths = drawn_paths(server)
        finally:
            viewer.close()
    assert {"/meshcat/twin/board/plate", "/meshcat/twin/ball/ball"} <= paths
    assert any(p.startswith("/meshcat/twin/human_hand/") for p in paths)
    assert any(p.startswith("/meshcat/twin/link_") or "mico" in p for p in paths), sorted(paths)[:20]
    assert any("twin_page/status" in p for p in paths)
    hidden = ("reward_map", "goal", "twin_hud", "grip_force", "trail", "twin_colorbar", "contacts")
    assert not [p for p in paths if any(word in p for word in hidden)]


def test_the_experimenter_page_shows_the_map_goals_line_and_arrow():
    env = twin.load("open", seed=0, steps=20)
    with MeshcatConnection() as server:
        viewer = board_viewer(env, preset("experimenter", zmq_url=server.zmq_url, overlay_hz=1000.0))
        try:
            viewer.set_reward_map(np.ones((4, 4)), env.task.info.ball_extent)
            viewer.set_policy_goal(np.array([0.05, 0.0]))
            run_episode(env, lambda obs: np.zeros(2), observers=[viewer])
            viewer.close()
            paths = drawn_paths(server)
        finally:
            viewer.close()
    for part in ("reward_map", "policy_goal", "twin_hud", "grip_force/shaft"):
        assert any(part in p for p in paths), part


def test_a_status_can_be_hidden_again_and_a_bad_progress_is_refused():
    env = twin.load("open", seed=0, steps=5)
    with MeshcatConnection() as server:
        viewer = board_viewer(env, ViewerOptions(zmq_url=server.zmq_url))
        try:
            viewer.show_status("Press SPACE when ready")
            assert viewer.flush()
            assert any("twin_page/status" in p for p in drawn_paths(server))
            viewer.show_status(None)
            assert viewer.flush()
            assert not any("twin_page/status" in p for p in drawn_paths(server))
            with pytest.raises(ViewerError, match=r"\[0, 1\]"):
                viewer.show_status("x", progress=float("nan"))
        finally:
            viewer.close()


@pytest.mark.parametrize("bad", [{"view": "sky"}, {"rate_hz": 0}, {"host": "every"}, {"web_port": 70000}])
def test_bad_options_are_refused_naming_what_is_valid(bad):
    with pytest.raises(ViewerError, match="valid|must|expected"):
        ViewerOptions(**bad)


def test_an_unknown_preset_names_the_presets():
    with pytest.raises(ViewerError, match="experimenter, participant"):
        preset("audience")


@pytest.mark.slow
def test_the_page_is_on_127_0_0_1_unless_a_host_opens_it():
    outward = public_address("0.0.0.0")
    if outward.startswith("127.") or not outward[0].isdigit():
        pytest.fail(f"this machine has no outward IPv4 address to check against (got {outward!r})")
    with MeshcatConnection() as local:
        port = int(local.web_url.rsplit(":", 1)[1].split("/")[0])
        assert local.web_url.startswith("http://127.0.0.1:")
        assert reachable("127.0.0.1", port)
        assert not reachable(outward, port)
        zmq_port = int(local.zmq_url.rsplit(":", 1)[1])
        assert not reachable(outward, zmq_port)
    with MeshcatConnection(host="0.0.0.0") as opened:
        port = int(opened.web_url.rsplit(":", 1)[1].split("/")[0])
        assert opened.web_url == f"http://{outward}:{port}/static/"  # what a browser elsewhere opens
        assert reachable(outward, port)
        assert not reachable(outward, int(opened.zmq_url.rsplit(":", 1)[1]))  # commands: this machine only


@pytest.mark.slow
def test_with_the_participant_s_page_opened_to_the_network_the_experimenter_s_stays_on_127_0_0_1(capsys):
    import argparse

    from cli.commands.common import session_viewer

    outward = public_address("0.0.0.0")
    if outward.startswith("127.") or not outward[0].isdigit():
        pytest.fail(f"this machine has no outward IPv4 address to check against (got {outward!r})")
    args = argparse.Namespace(meshcat=True, meshcat_url=None, meshcat_host="0.0.0.0", keep_open=False,
                              view=None, view_preset="experimenter", experimenter_page=True)
    with session_viewer(args, participant=True):
        lines = capsys.readouterr().out.splitlines()
        participant = next(l for l in lines if l.startswith("meshcat: open ")).split()[2]
        experimenter = next(l for l in lines if "experimenter's page" in l).split()[-1]
        participant_port = int(participant.rsplit(":", 1)[1].split("/")[0])
        experimenter_port = int(experimenter.rsplit(":", 1)[1].split("/")[0])
        assert participant.startswith(f"http://{outward}:") and reachable(outward, participant_port)
        assert experimenter.startswith("http://127.0.0.1:")
        assert reachable("127.0.0.1", experimenter_port)
        assert not reachable(outward, experimenter_port), "the map and goals are open to the network"


def test_the_experimenter_s_page_opens_to_the_network_only_by_its_own_option():
    from twin.viewer.options import experimenter_page

    participant = ViewerOptions.participant(host="0.0.0.0")
    assert experimenter_page(ViewerOptions(host="0.0.0.0")).host == "127.0.0.1"
    opened = experimenter_page(ViewerOptions(), "0.0.0.0")
    assert opened.host == "0.0.0.0" and opened.reward_map and opened.notice is None
    assert participant.view == "person" and "paused" in participant.notice


def test_help_says_where_the_page_is_served(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--meshcat-host ADDR" in text and "127.0.0.1" in text and "--view-preset" in text


def test_a_bad_meshcat_host_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--meshcat", "--meshcat-host", "everywhere"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "twin run: error:" in err and "0.0.0.0" in err


@pytest.mark.slow
def test_a_paused_session_leaves_participant_words_on_the_participant_s_page_and_none_on_the_experimenter_s():
    from twin.viewer.page_status import PAUSED_WORDS

    env = twin.load("open", seed=0, steps=5)

    def held(server: MeshcatConnection) -> dict:
        objects = {c["path"]: c["object"] for c in server.scene_commands() if c["type"] == "set_object"}
        return {p: o["object"]["userData"] for p, o in objects.items() if p.startswith("/meshcat/twin_page/")}

    with MeshcatConnection() as server, MeshcatConnection() as other:
        person = board_viewer(env, ViewerOptions.participant(zmq_url=server.zmq_url))
        everything = board_viewer(env, ViewerOptions(zmq_url=other.zmq_url))
        for viewer in (person, everything):
            viewer.show_status("paused after episode 2 of 3; the session continues from its folder")
            viewer.show_end(finished=False)
            assert viewer.flush()
            viewer.close()
        pages = held(server), held(other)
    assert pages[0]["/meshcat/twin_page/status"]["lines"] == [PAUSED_WORDS]
    assert pages[0]["/meshcat/twin_page/notice"]["text"] == PAUSED_WORDS
    assert "/meshcat/twin_page/notice" not in pages[1], "the experimenter's page keeps the developer's notice"
    assert not any("folder" in line for page in pages for line in page["/meshcat/twin_page/status"]["lines"])
