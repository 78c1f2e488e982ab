"""A session seen in meshcat: the map after every episode, both goals; its replay shows each map."""

from __future__ import annotations

import base64
import functools
import re

import numpy as np
import pytest

from cli.main import main
from learning.agent.ppo import PPOConfig, make_ppo
from learning.study.session import SessionConfig, run_session
from twin.gym_env import BoardEnv
from twin.viewer import MeshcatConnection, ViewerOptions, board_viewer
from twin.viewer.overlays import reward_texture_png

TINY = PPOConfig(n_steps=32, batch_size=16)


class Watching:
    """A real viewer whose map and policy-goal updates are also kept here."""

    def __init__(self, env, zmq_url: str, seen: dict) -> None:
        self.viewer = board_viewer(env, ViewerOptions(zmq_url=zmq_url))
        self.seen = seen
        seen.setdefault("maps", [])
        seen.setdefault("labels", [])
        seen.setdefault("policy_goals", [])
        seen.setdefault("steps", 0)

    def set_reward_map(self, values, extent, label="reward") -> None:
        self.seen["maps"].append(np.array(values))
        self.seen["labels"].append(label)
        self.viewer.set_reward_map(values, extent, label=label)

    def set_policy_goal(self, goal) -> None:
        self.seen["policy_goals"].append(np.array(goal))
        self.viewer.set_policy_goal(goal)

    def on_step(self, physics) -> None:
        self.seen["steps"] += 1
        self.viewer.on_step(physics)

    def __getattr__(self, name):
        return getattr(self.viewer, name)


def watching(env, zmq_url, seen):
    return Watching(env, zmq_url, seen)


def learned(v: np.ndarray) -> np.ndarray:
    """A saved map as the session's policy trains on it: the log rescale to [0, 1]."""
    from learning.agent.reward_env import UNIT_RANGE_SCALE

    return np.log1p((v - v.min()) / UNIT_RANGE_SCALE) / np.log1p((v.max() - v.min()) / UNIT_RANGE_SCALE)


def drawn_reward_png(commands: list[dict]) -> bytes:
    found = [c for c in commands if c["type"] == "set_object" and c["path"] == "/meshcat/twin/board/reward_map"]
    url = found[-1]["object"]["images"][0]["url"]
    return base64.b64decode(re.sub(r"^data:image/png;base64,", "", url))


@pytest.fixture(scope="module")
def watched_session(tmp_path_factory):
    policy = tmp_path_factory.mktemp("policy") / "fixed_open.zip"
    make_ppo(BoardEnv("open", steps=10), TINY, seed=0).save(policy)
    config = SessionConfig("open", "evl", subject=2, seed=0, iterations=2, steps=30, validation_steps=30, ppo=TINY)
    out = tmp_path_factory.mktemp("session")
    seen: dict = {}
    with MeshcatConnection() as server:
        factory = functools.partial(watching, zmq_url=server.zmq_url, seen=seen)
        result = run_session(config, out, policy_path=policy, viewer_factory=factory)
        yield result, out, seen, server


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_watched_session_shows_what_the_learner_sees_after_every_episode_and_the_policy_s_goal(watched_session):
    result, out, seen, _ = watched_session
    saved = sorted((out / "reward_maps").glob("map_*.npz"))
    assert len(seen["maps"]) == len(saved) == len(result.iterations) + 1
    for values, path in zip(seen["maps"], saved):
        with np.load(path) as m:
            v = m["values"]
        np.testing.assert_allclose(values, learned(v), atol=1e-12)
    assert set(seen["labels"]) == {"reward the learner sees (log rescale)"}
    assert len(seen["policy_goals"]) == len(saved)
    np.testing.assert_allclose(seen["policy_goals"][0], out_start := result.iterations[0]["policy_goal"])
    assert out_start is not None
    # Every training and the validation step was seen (each episode's reset too).
    assert seen["steps"] == sum(r["steps"] for r in result.iterations) + result.validation["steps"]


@pytest.mark.timeout(240)
def test_replaying_an_episode_of_the_session_shows_the_map_it_ran_under_as_the_learner_saw_it(watched_session, capsys):
    _, out, _, server = watched_session
    recording = out / "recordings" / "episode_0001.npz"
    assert main(["replay", str(recording), "--meshcat-url", server.zmq_url]) == 0
    assert "map_0001.npz" in capsys.readouterr().out
    with np.load(out / "reward_maps" / "map_0001.npz") as m:
        assert drawn_reward_png(server.scene_commands()) == reward_texture_png(learned(m["values"]))
    commands = server.scene_commands()
    assert any(c["path"] == "/meshcat/twin/board/policy_goal" for c in commands if c["type"] == "set_transform")
    assert any(c["type"] == "set_animation" and c["path"] == "/meshcat/twin" for c in commands)


@pytest.mark.timeout(240)
def test_a_replay_has_the_live_view_s_trail_grip_arrow_and_heads_up_line_ending_at_its_last_time(watched_session, capsys):
    from twin.recording import read_episode
    from twin.viewer.hud import HUD_PATH

    _, out, _, server = watched_session
    recording = out / "recordings" / "episode_0001.npz"
    assert main(["replay", str(recording), "--meshcat-url", server.zmq_url]) == 0
    commands = server.scene_commands()
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/twin/board/trail/dot_0", "/meshcat/twin/grip_force/shaft"} <= objects
    huds = sorted(int(p.rsplit("_", 1)[1]) for p in objects if p.startswith(f"{HUD_PATH}/at_"))
    t = np.asarray(read_episode(recording)["t"])
    assert huds[0] == 0 and huds[-1] == len(t) - 1, "the line's last image is the episode's last step"
    animation = next(c for c in commands if c["type"] == "set_animation")["animations"]
    tracked = {a["path"]: {t["name"] for t in a["clip"]["tracks"]} for a in animation}
    assert ".position" in tracked["/meshcat/twin/board/trail/dot_0"]
    assert ".scale" in tracked["/meshcat/twin/grip_force/shaft"]
    assert ".visible" in tracked[f"{HUD_PATH}/at_{huds[-1]}"]


@pytest.mark.slow
def test_an_experiment_view_of_a_session_it_does_not_run_names_the_ones_it_does(tmp_path, capsys):
    out = tmp_path / "experiment"
    argv = ["experiment", "--boards", "open", "--methods", "evl", "--subjects", "2", "--out", str(out),
            "--view-session", "open/evl/5"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "open/evl/0, open/evl/1" in err
    assert not out.exists()
