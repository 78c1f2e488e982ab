"""In a real browser: headless chromium draws the streamed twin, and the ball moves in it.

Chromium is Debian's package (``make test`` installs it when missing); it runs headless with WebGL on
SwiftShader (software) and is driven over the DevTools protocol on a pipe, so one page
stays open while the run streams and two screenshots are taken from it.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time

import numpy as np
import pytest
from PIL import Image
from ports import free_tcp_port

import twin
from control.human import Human
from robots.pacing import Pacer
from twin.run import run_episode
from twin.viewer import MeshcatViewer, ViewerOptions, board_view

CHROMIUM = "chromium"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",  # CI runs as root
    "--disable-gpu",
    "--use-angle=swiftshader",  # WebGL in software
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=800,600",
    "--remote-debugging-pipe",
)


def need_chromium() -> None:
    """Fails (never skips) a test where chromium is missing, saying how to install it."""
    if shutil.which(CHROMIUM) is None:
        pytest.fail("chromium is not installed; install Debian's: apt-get install -y chromium (.ci/run and make test do)")


class HeadlessChromium:
    """One chromium page at ``url``, driven over the DevTools protocol (fds 3 and 4)."""

    def __init__(self, url: str, window: tuple[int, int] = (800, 600)) -> None:
        flags = [f"--window-size={window[0]},{window[1]}" if f.startswith("--window-size") else f for f in CHROMIUM_FLAGS]
        self._profile = tempfile.TemporaryDirectory(ignore_cleanup_errors=True)
        to_chromium, self._commands = os.pipe()
        self._replies, from_chromium = os.pipe()
        # bash puts the pipes on the fds chromium expects (no preexec_fn: threads run).
        self.process = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{to_chromium} 4>&{from_chromium}', CHROMIUM,
             *flags, f"--user-data-dir={self._profile.name}", url],
            pass_fds=(to_chromium, from_chromium),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        os.close(to_chromium)
        os.close(from_chromium)
        self._buffer = b""
        self._id = 0
        page = next(t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self._session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._commands, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._replies, 1 << 16)
                if not chunk:
                    raise RuntimeError("chromium closed its DevTools pipe")
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", self._session, expression=expression, returnByValue=True)
        return result["result"].get("value")

    def viewport(self, width: int, height: int) -> None:
        """Makes the page's viewport exactly ``width`` x ``height`` [px] (the window's
        size leaves a headless window's own bars out of it)."""
        self.call("Emulation.setDeviceMetricsOverride", self._session, width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    def screenshot(self) -> np.ndarray:
        data = self.call("Page.captureScreenshot", self._session, format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))

    def close(self) -> None:
        try:
            self.call("Browser.close")
            self.process.wait(timeout=10)
        except (RuntimeError, OSError, subprocess.TimeoutExpired):
            os.killpg(self.process.pid, 9)  # the group of the chromium this test started
            self.process.wait()
        os.close(self._commands)
        os.close(self._replies)
        self._profile.cleanup()


class TiltingHuman(Human):
    """Tilts the board about its pitch axis in the direction the test sets; stops on request."""

    def __init__(self) -> None:
        self.pitch_rate = 1.0
        self.stop = False

    def act(self, observation) -> np.ndarray:
        return np.array([0.0, self.pitch_rate])

    @property
    def wants_to_stop(self) -> bool:
        return self.stop


class BallProbe:
    """Keeps the ball's latest position on the board (x, y) [m]."""

    def __init__(self) -> None:
        self.p_board_ball = np.zeros(2)

    def on_reset(self, physics) -> None:
        self.on_step(physics)

    def on_step(self, physics) -> None:
        self.p_board_ball = physics.ball_in_board()[0][:2]

    def close(self) -> None:
        pass


def red_ball_pixels(image: np.ndarray) -> np.ndarray:
    """(row, column) of the pixels in the ball's red (rgba 0.85 0.1 0.1, lit or shaded)."""
    rgb = image.astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.argwhere((r > 90) & (r > 2.2 * g) & (r > 2.2 * b))


def goal_green_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels in the goal marker's green (0x1fd655)."""
    rgb = image.astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.argwhere((g > 120) & (g > 1.8 * r) & (g > 1.4 * b))


def reward_teal_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels of the reward map's middle values (viridis' teal over the tan board)."""
    rgb = image.astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.argwhere((g > r + 50) & (b > r + 40) & (np.abs(g - b) < 30))


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_the_streamed_twin_is_drawn_in_chromium_and_the_ball_moves_between_screenshots(tmp_path):
    need_chromium()
    human = TiltingHuman()
    env = twin.load("walled", seed=0, human=human, steps=4000)
    viewer = MeshcatViewer(
        env.physics.model.ptr,
        goal_source=lambda: np.array([0.0, 0.1]),
        **board_view(env.physics.model.ptr, env.task.info),
    )
    extent = env.task.info.ball_extent
    viewer.set_reward_map(np.tile(np.linspace(0.0, 1.0, 16)[:, None], (1, 8)), extent)  # grows along x
    probe = BallProbe()
    # The robot follows the human's command, so the board tilts fully and the ball rolls.
    loop = threading.Thread(
        target=run_episode,
        args=(env, lambda obs: obs["human_action"]),
        kwargs={"observers": [viewer, probe, Pacer(env.control_timestep() / 1.0)]},
        daemon=True,
    )
    browser = HeadlessChromium(viewer.web_url)
    try:
        loop.start()
        wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                   60, "the page to receive the scene")
        wait_until(lambda: probe.p_board_ball[0] > 0.2, 30, "the ball to roll to +x")
        viewer.flush()
        time.sleep(0.5)  # a few frames for the page to draw the latest pose
        first = browser.screenshot()
        human.pitch_rate = -1.0
        wait_until(lambda: probe.p_board_ball[0] < -0.2, 30, "the ball to roll to -x")
        viewer.flush()
        time.sleep(0.5)
        second = browser.screenshot()
    finally:
        human.stop = True
        loop.join(timeout=10)
        browser.close()
        viewer.close()
    Image.fromarray(first).save(tmp_path / "first.png")
    Image.fromarray(second).save(tmp_path / "second.png")

    for image in (first, second):
        assert image.std() > 20, "the page is blank"
        assert len(red_ball_pixels(image)) >= 30, "the ball's red is missing"
        assert len(goal_green_pixels(image)) >= 20, "the goal marker is missing"
        assert len(reward_teal_pixels(image)) >= 100, "the reward map's texture is missing"
    moved = np.linalg.norm(red_ball_pixels(first).mean(axis=0) - red_ball_pixels(second).mean(axis=0))
    assert moved > 40, f"the ball's image moved only {moved:.0f} px"


def arm_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels of the MICO's dark carbon and black fingers (neutral, dark)."""
    rgb = image.astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.argwhere((rgb.max(axis=-1) < 70) & (np.abs(r - g) < 12) & (np.abs(g - b) < 14))


def board_tan_pixels(image: np.ndarray) -> np.ndarray:
    """Pixels of the board's wooden tan (walls, rim, uncovered plate)."""
    rgb = image.astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return np.argwhere((r > 120) & (r > g + 15) & (g > b + 25))


def hud_rows(image: np.ndarray) -> tuple[int, int]:
    """(dark strip pixels, white text pixels) in the top fifth of the page, where the
    heads-up line hangs."""
    top = image[: image.shape[0] // 5].astype(float)
    dark = (top.max(axis=-1) < 45).sum()
    white = (top.min(axis=-1) > 170).sum()  # the text, antialiased, 85 % opaque
    return int(dark), int(white)


class MeshcatServer:
    """A real ``meshcat-server`` process on free ports (the page on zmq port + 1000)."""

    def __init__(self) -> None:
        import re
        import sys

        # meshcat-server picks its ports itself (zmq from 6000, web from 7000, the first free).
        self.process = subprocess.Popen(
            [os.path.join(os.path.dirname(sys.executable), "meshcat-server")],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True,
        )
        lines = [self.process.stdout.readline(), self.process.stdout.readline()]
        self.zmq_url = re.search(r"tcp://[\d.]+:\d+", lines[0]).group(0)
        self.web_url = re.search(r"http://[\d.]+:\d+/static/", lines[1]).group(0)

    def close(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=10)


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_second_run_on_one_meshcat_server_shows_its_meshed_arm_board_ball_map_and_line_alone(tmp_path):
    from twin.viewer import MeshcatConnection, board_viewer

    need_chromium()
    server = MeshcatServer()
    try:
        first_env = twin.load("open", seed=0, steps=10)
        first = board_viewer(first_env, ViewerOptions(zmq_url=server.zmq_url))
        first.set_reward_map(np.ones((4, 4)), first_env.task.info.ball_extent)
        run_episode(first_env, lambda obs: np.zeros(2), observers=[first])
        first.flush()
        first.close()

        env = twin.load("walled", seed=0, steps=60)
        viewer = board_viewer(env, ViewerOptions(zmq_url=server.zmq_url))
        viewer.set_reward_map(np.tile(np.linspace(0.0, 1.0, 16)[:, None], (1, 8)), env.task.info.ball_extent)
        viewer.set_policy_goal(np.array([0.0, 0.1]))
        run_episode(env, lambda obs: np.array([0.0, 0.3]), observers=[viewer, Pacer(env.control_timestep() / 4.0)])
        assert viewer.flush()
        viewer.close()
        with MeshcatConnection(server.zmq_url) as probe:
            objects = {c["path"] for c in probe.scene_commands() if c["type"] == "set_object"}
        browser = HeadlessChromium(server.web_url)
        try:
            wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                       60, "the page to receive the scene")
            time.sleep(2.0)  # the page draws the textures it decoded
            image = browser.screenshot()
        finally:
            browser.close()
    finally:
        server.close()
    Image.fromarray(image).save(tmp_path / "second_run.png")

    assert not any("aruco_4" in p or "aruco_7" in p for p in objects), "the first run's markers are left over"
    assert "/meshcat/twin/board/wall_pos_x" in objects and "/meshcat/twin/mico:link_2/mico:link_2_visual" in objects
    assert image.std() > 20, "the page is blank"
    assert len(arm_pixels(image)) >= 3000, "the meshed arm is missing"
    assert len(board_tan_pixels(image)) >= 300, "the board is missing"
    assert len(red_ball_pixels(image)) >= 30, "the ball's red is missing"
    assert len(reward_teal_pixels(image)) >= 100, "the reward map's texture is missing"
    dark, white = hud_rows(image)
    assert dark >= 3000 and white >= 150, f"the heads-up line is missing ({dark} dark, {white} white pixels)"


def page_has(browser: HeadlessChromium, path: str) -> bool:
    """Whether the page's scene tree holds ``path`` (without creating it, as ``find`` would)."""
    parts = json.dumps(path.strip("/").split("/"))
    return bool(browser.evaluate(
        f"(function () {{ var n = viewer.scene_tree; for (var p of {parts}) {{ n = n.children[p];"
        f" if (n === undefined) return false; }} return true; }})()"
    ))


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_tab_left_open_says_the_run_ended_then_shows_the_next_run_on_the_same_address(tmp_path):
    from twin.viewer import board_viewer

    need_chromium()
    first_env = twin.load("open", seed=0, steps=20)
    # A port of the OS's choosing, not the default search from 7000: a test on the other
    # worker could take 7000 between this run's end and the next run's start.
    first = board_viewer(first_env, ViewerOptions(web_port=free_tcp_port()))
    address = first.web_url
    port = int(address.rsplit(":", 1)[1].split("/")[0])
    browser = HeadlessChromium(address)
    second = None
    try:
        run_episode(first_env, lambda obs: np.zeros(2), observers=[first])
        assert first.flush()
        wait_until(lambda: page_has(browser, "meshcat/twin/board"), 60, "the page to show the first run")
        assert not page_has(browser, "meshcat/twin/board/wall_pos_x")  # the open board has no walls
        first.close()  # the run ends, and its server with it
        wait_until(lambda: browser.evaluate("window.twinRunEnded === true"), 20, "the page to notice the end")
        notice = browser.evaluate("document.getElementById('twin-notice').innerText")
        assert "run has ended" in notice and "twin run --meshcat" in notice
        assert browser.evaluate("getComputedStyle(document.getElementById('twin-notice')).display") == "block"
        ended = browser.screenshot()

        env = twin.load("walled", seed=0, steps=60)
        second = board_viewer(env, ViewerOptions(web_port=port))  # the next run, on the same address
        assert second.web_url == address
        run_episode(env, lambda obs: np.array([0.0, 0.3]), observers=[second, Pacer(env.control_timestep() / 4.0)])
        assert second.flush()
        wait_until(lambda: bool(browser.evaluate("typeof viewer !== 'undefined' && !window.twinRunEnded"))
                   and page_has(browser, "meshcat/twin/board/wall_pos_x"), 60, "the tab to show the second run")
        time.sleep(2.0)  # the page draws the textures it decoded
        shown = browser.screenshot()
        hidden = browser.evaluate("getComputedStyle(document.getElementById('twin-notice')).display")
        camera = "(function () { var p = viewer.camera.position; return [p.x, p.y, p.z]; })()"
        start = browser.evaluate(camera)
        browser.evaluate("document.querySelectorAll('#twin-views button')[1].click()")  # "Board from above"
        above = browser.evaluate(camera)
    finally:
        browser.close()
        first.close()
        if second is not None:
            second.close()
    Image.fromarray(ended).save(tmp_path / "ended.png")
    Image.fromarray(shown).save(tmp_path / "next_run.png")

    assert hidden == "none", "the notice stays over the next run"
    assert above[1] > 1.0 and above != start, f"the board-from-above button left the camera at {above}"
    assert len(board_tan_pixels(shown)) >= 300 and len(red_ball_pixels(shown)) >= 30, "the second run is not drawn"


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_in_a_narrow_window_the_heads_up_line_and_the_colour_bar_are_whole(tmp_path):
    from twin.viewer import board_viewer

    need_chromium()
    env = twin.load("walled", seed=0, steps=40)
    viewer = board_viewer(env, ViewerOptions())
    viewer.set_reward_map(np.tile(np.linspace(0.0, 1.0, 16)[:, None], (1, 8)), env.task.info.ball_extent)
    browser = HeadlessChromium(viewer.web_url, window=(520, 800))
    try:
        run_episode(env, lambda obs: np.array([0.0, 0.3]), observers=[viewer])
        assert viewer.flush()
        wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                   60, "the page to receive the scene")
        time.sleep(2.0)
        image = browser.screenshot()
    finally:
        browser.close()
        viewer.close()
    Image.fromarray(image).save(tmp_path / "narrow.png")

    # Below meshcat's "Open Controls" bar (the top 24 px), above the scene.
    top = image[24 : image.shape[0] // 4].astype(float)
    # The strips' 85-90 % dark grey over the sky.
    strip = (top.max(axis=-1) < 80).sum(axis=0) > 20  # columns crossed by the dark strips
    columns = np.flatnonzero(strip)
    assert len(columns) > 0.5 * image.shape[1], "the heads-up line is missing or tiny"
    assert columns[0] > 3 and columns[-1] < image.shape[1] - 4, (
        f"the strips run off the {image.shape[1]} px page (columns {columns[0]}-{columns[-1]})")
    text = (top.min(axis=-1) > 170)[:, columns[0] : columns[-1]].sum()
    assert text >= 150, "the line's text is missing"
    viridis_yellow = (top[..., 0] > 180) & (top[..., 1] > 180) & (top[..., 2] < 90)
    assert viridis_yellow.sum() >= 20, "the colour bar's top end is missing"


STATUS_LINES = """(function () {
  var out = [];
  document.querySelectorAll('#twin-status .twin-line').forEach(function (line) {
    var r = line.getBoundingClientRect();
    out.push({text: line.innerText, size: parseFloat(getComputedStyle(line).fontSize),
              left: r.left, right: r.right, top: r.top, bottom: r.bottom,
              wide: line.scrollWidth <= line.clientWidth + 1});
  });
  return {lines: out, width: window.innerWidth, height: window.innerHeight,
          shown: getComputedStyle(document.getElementById('twin-status')).display};
})()"""


def readable_lines(browser: HeadlessChromium) -> list[str]:
    """The status's lines, each checked to be inside the viewport, whole and >= 20 px."""
    page = browser.evaluate(STATUS_LINES)
    assert page["shown"] == "block", "the status is hidden"
    for line in page["lines"]:
        assert line["size"] >= 20, f"{line['text']!r} is {line['size']} px"
        assert 0 <= line["left"] and line["right"] <= page["width"], f"{line['text']!r} runs off the page sideways"
        assert 0 <= line["top"] and line["bottom"] <= page["height"], f"{line['text']!r} runs off the page"
        assert line["wide"], f"{line['text']!r} is clipped"
    return [line["text"] for line in page["lines"]]


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_participant_reads_what_to_press_the_countdown_and_the_pause_in_large_type_inside_the_page(tmp_path):
    from twin.realtime.episode_status import DONE_KEYS, READY_KEYS, RERECORD_KEYS, EpisodeStatus
    from twin.viewer import board_viewer
    from twin.viewer.page_status import PAUSED_WORDS

    need_chromium()
    env = twin.load("walled", seed=0, steps=20)
    viewer = board_viewer(env, ViewerOptions.participant())
    browser = HeadlessChromium(viewer.web_url, window=(1280, 800))
    try:
        browser.viewport(1280, 800)
        wait_until(lambda: (browser.evaluate("viewer.num_messages_received") or 0) > len(viewer.scene.shapes),
                   60, "the page to receive the scene")
        env.reset()
        viewer.show_start(env.physics)  # the ready screen: the reset scene
        viewer.show_status(EpisodeStatus("ready", 2, 3).text())
        assert viewer.flush()
        wait_until(lambda: "SPACE" in (browser.evaluate("document.getElementById('twin-status').innerText") or ""),
                   20, "the ready prompt")
        time.sleep(2.0)  # the page draws the textures it decoded
        ready = readable_lines(browser)
        ready_image = browser.screenshot()

        lost = EpisodeStatus("episode", 2, 3, seconds_left=7.0, note="input lost: the hand holds")
        viewer.show_status(lost.text())
        assert viewer.flush()
        wait_until(lambda: "7 s left" in (browser.evaluate("document.getElementById('twin-status').innerText") or ""),
                   20, "the countdown")
        running = readable_lines(browser)
        running_image = browser.screenshot()
        browser.viewport(520, 800)
        time.sleep(0.5)
        narrow = readable_lines(browser)  # a narrow window wraps the lines, never cuts them

        viewer.show_end(finished=False)
        assert viewer.flush()
        wait_until(lambda: "paused" in (browser.evaluate("document.getElementById('twin-status').innerText") or ""),
                   20, "the pause")
        paused = readable_lines(browser)
        viewer.close()  # its server ends with it
        wait_until(lambda: browser.evaluate("window.twinRunEnded === true"), 20, "the page to notice the end")
        notice = browser.evaluate("document.getElementById('twin-notice').innerText")
        notice_size = float(browser.evaluate("parseFloat(getComputedStyle(document.getElementById('twin-notice')).fontSize)"))
    finally:
        browser.close()
        viewer.close()
    Image.fromarray(ready_image).save(tmp_path / "ready.png")
    Image.fromarray(running_image).save(tmp_path / "running.png")

    assert ready_image.shape[:2] == (800, 1280)
    assert ready == ["episode 2 of 3", f"{READY_KEYS}, or {DONE_KEYS}"]
    assert running == ["episode 2 of 3", "7 s left", DONE_KEYS, RERECORD_KEYS, "input lost: the hand holds"]
    assert narrow == running
    assert paused == [PAUSED_WORDS]
    assert notice.strip() == PAUSED_WORDS and "twin run" not in notice and notice_size >= 20
    assert len(board_tan_pixels(ready_image)) >= 3000, "the board does not fill the participant's view"
    assert len(red_ball_pixels(ready_image)) >= 100, "the ball is missing or tiny"
