"""Screenshots for docs/viewer.md in headless chromium (1280 x 800), driven as
tests/test_meshcat_browser.py drives it::

    PYTHONPATH=$PWD MUJOCO_GL=egl python scripts/viewer_screenshots.py docs open walled grip session replay

``open``, ``walled``: each board live; ``grip``: the walled board from the side with
``--show-collision`` and ``--contacts``; ``session``: a 3-episode EVL session on the open
board, its map from above; ``replay``: episode 2 of that session (run ``session`` first:
its folder stays in the temp directory).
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

tb.CHROMIUM_FLAGS = tuple("--window-size=1280,800" if f.startswith("--window-size") else f for f in tb.CHROMIUM_FLAGS)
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
    browser = tb.HeadlessChromium(viewer.web_url)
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
        browser = tb.HeadlessChromium(server.web_url)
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


if __name__ == "__main__":
    main(sys.argv[1:])
