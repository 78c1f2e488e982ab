"""Screenshots for docs/viewer.md in headless chromium (1280 x 800), driven as
tests/test_meshcat_browser.py drives it::

    PYTHONPATH=$PWD MUJOCO_GL=egl python scripts/viewer_screenshots.py docs open walled grip session replay participant

``open``, ``walled``: each board live; ``grip``: the walled board from the side with
``--show-collision`` and ``--contacts``; ``session``: a 3-episode EVL session on the open
board, its map from above; ``replay``: episode 2 of that session (run ``session`` first:
its folder stays in the temp directory); ``participant``: the participant's page (the
``participant`` preset, from the person's side) at the ready prompt after the reset, and
in an episode with its countdown and an input-lost note.
"""

from __future__ import annotations

import pathlib
import sys
import tempfile
import threading
import time

from PIL import Image

sys.path.insert(0, "tests")
import test_meshcat_browser as tb  # noqa: E402  (the chromium driver of the tests)

import twin  # noqa: E402
from robots.pacing import Pacer  # noqa: E402
from twin.run import run_episode  # noqa: E402
from twin.viewer import MeshcatConnection, ViewerOptions, board_viewer  # noqa: E402

PAGE = (1280, 800)  # [px] the page's viewport in every screenshot


def browser_at(url: str) -> tb.HeadlessChromium:
    """A headless chromium page at ``url`` whose viewport is :data:`PAGE`."""
    browser = tb.HeadlessChromium(url, window=PAGE)
    browser.viewport(*PAGE)
    return browser

SESSION = pathlib.Path(tempfile.gettempdir()) / "viewer_screenshots_session"
LIVE_SECONDS = 6.0  # [s] of a live run before its screenshot


def live(out: pathlib.Path, board: str, name: str, view: str = "perspective", **options) -> None:
    """A live run that tilts the board, photographed after :data:`LIVE_SECONDS`."""
    human = tb.TiltingHuman()
    human.pitch_rate = 0.6
    env = twin.load(board, seed=0, human=human, steps=4000)
    viewer = board_viewer(env, ViewerOptions(view=view, **options))
    loop = threading.Thread(
        target=run_episode, args=(env, lambda obs: obs["human_action"]),
        kwargs={"observers": [viewer, Pacer(env.control_timestep())]}, daemon=True,
    )
    browser = browser_at(viewer.web_url)
    try:
        loop.start()
        tb.wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                      60, "the scene")
        time.sleep(LIVE_SECONDS)
        viewer.flush()
        time.sleep(1.5)  # the page draws what it decoded
        Image.fromarray(browser.screenshot()).save(out / name)
    finally:
        human.stop = True
        loop.join(timeout=10)
        browser.close()
        viewer.close()


def shows(browser: tb.HeadlessChromium, words: str) -> None:
    """Waits until the page's status holds ``words`` (a loaded machine's page lags)."""
    status = "document.getElementById('twin-status').innerText"
    tb.wait_until(lambda: words in (browser.evaluate(status) or ""), 60, f"the page to show {words!r}")


def participant(out: pathlib.Path) -> None:
    """The participant's page: the ready screen (the reset scene, the prompt), then an
    episode running with its countdown and the note of a lost input."""
    from twin.realtime.episode_status import EpisodeStatus

    human = tb.TiltingHuman()
    human.pitch_rate = 0.5
    env = twin.load("walled", seed=0, human=human, steps=4000)
    viewer = board_viewer(env, ViewerOptions.participant())
    browser = browser_at(viewer.web_url)
    loop = threading.Thread(
        target=run_episode, args=(env, lambda obs: obs["human_action"]),
        kwargs={"observers": [viewer, Pacer(env.control_timestep())]}, daemon=True,
    )
    try:
        tb.wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                      60, "the scene")
        env.reset()
        viewer.show_start(env.physics)
        viewer.show_status(EpisodeStatus("ready", 2, 10).text())
        viewer.flush()
        shows(browser, "SPACE")
        time.sleep(2.0)
        Image.fromarray(browser.screenshot()).save(out / "meshcat_participant_ready.png")
        loop.start()
        for left in range(20, 16, -1):
            viewer.show_status(EpisodeStatus("episode", 2, 10, seconds_left=left, note="input lost: the hand holds").text())
            time.sleep(1.0)
        viewer.flush()
        shows(browser, "17 s left")
        time.sleep(1.5)
        Image.fromarray(browser.screenshot()).save(out / "meshcat_participant_episode.png")
    finally:
        human.stop = True
        if loop.is_alive():
            loop.join(timeout=10)
        browser.close()
        viewer.close()


def session(out: pathlib.Path, name: str, replay: bool) -> None:
    """A short session seen from above at its end, or (``replay``) its episode 2 replayed."""
    from cli.main import main
    from learning.agent.ppo import PPOConfig, make_ppo
    from learning.study.session import SessionConfig, run_session
    from twin.gym_env import BoardEnv

    SESSION.mkdir(exist_ok=True)
    tiny = PPOConfig(n_steps=32, batch_size=16)
    with MeshcatConnection() as server:
        if replay:
            main(["replay", str(SESSION / "s" / "recordings" / "episode_0002.npz"), "--meshcat-url", server.zmq_url])
        else:
            make_ppo(BoardEnv("open", steps=10), tiny, seed=0).save(SESSION / "p.zip")
            config = SessionConfig("open", "evl", subject=2, seed=0, iterations=3, steps=200, validation_steps=30, ppo=tiny)
            run_session(config, SESSION / "s", policy_path=SESSION / "p.zip",
                        viewer_factory=lambda env: board_viewer(env, ViewerOptions(zmq_url=server.zmq_url, view="top")))
        browser = browser_at(server.web_url)
        try:
            tb.wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > 50, 60, "the scene")
            time.sleep(5.0)  # a replay plays from its start: 5 s in
            Image.fromarray(browser.screenshot()).save(out / name)
        finally:
            browser.close()


def main(argv: list[str]) -> None:
    out, wanted = pathlib.Path(argv[0]), set(argv[1:])
    if "open" in wanted:
        live(out, "open", "meshcat_open.png")
    if "walled" in wanted:
        live(out, "walled", "meshcat_walled.png")
    if "grip" in wanted:
        live(out, "walled", "meshcat_collision_contacts.png", view="side", collision=True, contacts=True)
    if "session" in wanted:
        session(out, "meshcat_session_map.png", replay=False)
    if "replay" in wanted:
        session(out, "meshcat_replay.png", replay=True)
    if "participant" in wanted:
        participant(out)


if __name__ == "__main__":
    main(sys.argv[1:])
