"""A person trains the robot: live sessions and a participant study, driven without a person."""

from __future__ import annotations

import contextlib
import json
import math
import os
import pty
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from control.teleop.keyboard import KeyboardHuman
from control.teleop.udp import UdpHuman
from learning.errors import InvalidParameterError
from cli.commands.live_session import live_summary
from learning.study.live import MAX_LOST_IN_A_ROW, LiveOptions, LiveSession
from learning.study.participants import balanced_latin_square, check_participant_id, method_order
from learning.study.session import SessionConfig, pretrained_policy_path
from robots.pacing import FakeClock
from test_bad_input_cli import assert_one_error_line, twin_cli
from test_teleop import Sender
from twin.humans import make_subject
from twin.recording import read_episode
from twin.realtime.episode_status import StatusScreen

ROOT = Path(__file__).resolve().parents[1]


def policy_parameters(path: Path) -> list[torch.Tensor]:
    return [p.detach().clone() for p in PPO.load(path, device="cpu").policy.parameters()]


class Page:
    """A participant's page in a test: records each status text, and acts on some."""

    def __init__(self) -> None:
        self.texts: list[str] = []
        self.actions: list[tuple[str, callable]] = []

    def when(self, phrase: str, action) -> None:
        self.actions.append((phrase, action))

    def __call__(self, text: str) -> None:
        self.texts.append(text)
        for i, (phrase, action) in enumerate(self.actions):
            if phrase in text:
                del self.actions[i]
                action()
                return


def driven_by_udp(argv: list[str], pattern: Path, timeout: float) -> tuple[int, str, str]:
    """Runs ``twin ARGV`` (a live command on ``udp:127.0.0.1:0``) with the UDP helper
    replaying ``pattern`` at 20 Hz to the port it prints first; (exit code, stdout, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, cwd=ROOT,
    )  # fmt: skip
    sender = None
    try:
        port = int(re.search(r"udp 127\.0\.0\.1:(\d+)", proc.stdout.readline()).group(1))
        sender = subprocess.Popen(
            [sys.executable, "scripts/udp_teleop_send.py", "replay", "--pattern", str(pattern),
             "--rate", "20", "--port", str(port)],
            cwd=ROOT, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        stdout, stderr = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
        if sender is not None:
            sender.kill()
            sender.wait()
    return proc.returncode, stdout, stderr


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_a_udp_sender_at_20_hz_trains_the_robot_and_the_session_records_what_it_sent(tmp_path):
    pattern = np.column_stack([np.linspace(-0.9, 0.9, 97), 0.5 * np.sin(np.linspace(0, 6, 97))])
    np.save(tmp_path / "pattern.npy", pattern)
    out = tmp_path / "session"
    argv = ["train", "--human", "udp:127.0.0.1:0", "--board", "walled", "--iterations", "3", "--steps", "60",
            "--out", str(out)]  # fmt: skip
    code, stdout, stderr = driven_by_udp(argv, tmp_path / "pattern.npy", timeout=150)
    assert code == 0, stderr
    assert "3 training episodes; validation: U" in stdout
    session = json.loads((out / "session.json").read_text())
    assert len(session["iterations"]) == 3 and session["validation"]["steps"] == 60
    assert session["input"] == "udp:127.0.0.1:0" and not session["discarded"]
    sent = pattern.astype(np.float32).astype(float)  # the datagram carries float32 rates
    for row in [*session["iterations"], session["validation"]]:
        episode = read_episode(out / row["recording"])
        received = episode["human_action"][1:]
        distance = np.abs(received[:, None, :] - sent[None, :, :]).max(axis=2).min(axis=1)
        assert np.all(distance < 1e-7), "every command the twin used is one that was sent"
        assert len({tuple(r) for r in received}) > 0.5 * len(received)  # a fresh command most steps
        assert row["sigma"] == pytest.approx(np.abs(received).sum() + np.abs(episode["human_action"][0]).sum())
    waits = session["waits_s"]
    assert len(waits) == 3 and all(isinstance(w, float) and w > 0 for w in waits)
    assert all(row["ready_wait_s"] >= 0 and row["period_p50_ms"] > 0 for row in session["iterations"])
    # A sender that speaks is ready at once: the wait for ready is shorter than an episode's 3 s.
    assert all(row["ready_wait_s"] < 60 * 0.05 for row in session["iterations"][1:])
    before = policy_parameters(pretrained_policy_path("walled"))
    after = policy_parameters(out / "policy.zip")
    assert any(not torch.equal(a, b) for a, b in zip(before, after)), "the learner's policy changed"


def keyboard_session(tmp_path: Path, keys: list[tuple[str, bytes]]):
    """A live session of 3 episodes on the open board with a keyboard on a pseudo terminal,
    each key typed when the page shows its phrase; (its result, the page)."""
    master, slave = pty.openpty()
    human = KeyboardHuman(fd=slave)
    page = Page()
    for phrase, key in keys:
        page.when(phrase, lambda key=key: os.write(master, key))
    config = SessionConfig("open", "evl", 1, iterations=3, steps=400, validation_steps=40)
    try:
        session = LiveSession(config, tmp_path, human, LiveOptions(keys=human, clock=FakeClock(), screen=StatusScreen(None, (page,))))
        return session.run(), page
    finally:
        human.close()
        os.close(master)
        os.close(slave)


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_space_says_ready_and_g_ends_training_through_a_pseudo_terminal(tmp_path):
    result, page = keyboard_session(tmp_path, [
        ("episode 1 of 3: press SPACE", b" "),
        ("episode 2 of 3: press SPACE", b" "),
        ("episode 2 of 3 |", b"g"),  # the ball is where I want it
        ("validation episode: press SPACE", b" "),
    ])  # fmt: skip
    assert result.finished and not page.actions, page.texts
    record = json.loads((tmp_path / "session.json").read_text())
    assert [len(record["iterations"]), record["stopped_at"], record["stopped"]] == [2, 2, True]
    assert record["iterations"][0]["steps"] == 400 and record["iterations"][1]["steps"] < 400
    assert record["validation"]["steps"] == 40  # "done" does not cut the validation short
    assert len(record["waits_s"]) == 2
    # The stopping episode's policy is the one validated: no update after the stop.
    assert any("the robot is learning" in t for t in page.texts)


@contextlib.contextmanager
def udp_person(page: Page, starts_at: str):
    """A UDP input whose sender starts when ``page`` shows ``starts_at``; closed at the end."""
    human = UdpHuman(0)
    sender = Sender(human.address, lambda t: (0.3, -0.2), rate_hz=50)
    page.when(starts_at, sender.thread.start)
    try:
        yield human, sender
    finally:
        sender.stop.set()
        if sender.thread.ident is not None:
            sender.thread.join()
        human.close()


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_input_lost_then_a_pause_then_continuing_leave_a_consistent_folder(tmp_path):
    config = SessionConfig("walled", "evl", 2, iterations=3, steps=24, validation_steps=24)

    # 1: the sender falls silent in episode 2 (input lost); at the keep prompt, q.
    first = Page()
    with udp_person(first, "episode 1 of 3") as (human, sender):
        first.when("episode 2 of 3 |", sender.stop.set)
        first.when("the input was lost", lambda: human.request_stop("q pressed"))
        result = LiveSession(config, tmp_path, human, LiveOptions(screen=StatusScreen(None, (first,)))).run()
    assert result.paused and not (tmp_path / "session.json").exists()
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert len(progress["iterations"]) == 1
    assert [d["discarded"] for d in progress["discarded"]] == ["input lost"]
    assert progress["discarded"][0]["input_lost"] and progress["discarded"][0]["input_lost_steps"] > 0
    assert sorted(p.name for p in (tmp_path / "recordings").glob("*.npz")) == ["episode_0000.npz", "episode_0001.npz"]
    assert sorted(p.name for p in (tmp_path / "reward_maps").glob("*.npz")) == ["map_0000.npz", "map_0001.npz"]
    assert (tmp_path / "policy.zip").is_file()

    # 2: continuing; q in the middle of episode 3 pauses again, that episode kept out.
    second = Page()
    with udp_person(second, "episode 2 of 3") as (human, _):
        second.when("episode 3 of 3 |", lambda: human.request_stop("Ctrl-C"))
        session = LiveSession(config, tmp_path, human, LiveOptions(screen=StatusScreen(None, (second,))))
        assert session.resuming
        result = session.run()
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert result.paused and len(progress["iterations"]) == 2
    assert [d["discarded"] for d in progress["discarded"]] == ["input lost", "paused"]

    # 3: continuing to the end.
    third = Page()
    with udp_person(third, "episode 3 of 3") as (human, _):
        result = LiveSession(config, tmp_path, human, LiveOptions(screen=StatusScreen(None, (third,)))).run()
    assert result.finished
    record = json.loads((tmp_path / "session.json").read_text())
    assert len(record["iterations"]) == 3 and len(record["discarded"]) == 2
    names = [row["recording"] for row in [*record["iterations"], *record["discarded"]]]
    assert len(set(names)) == 5 and all((tmp_path / n).is_file() for n in names)
    assert len(list((tmp_path / "reward_maps").glob("*.npz"))) == 4  # the start and one per learned episode
    assert not any(row["input_lost"] for row in record["iterations"])
    # The datagrams over the session add up the three runs: at least every episode's.
    rows = [*record["iterations"], *record["discarded"], record["validation"]]
    assert record["datagrams"]["accepted"] >= sum(row["datagrams"]["accepted"] for row in rows) > 0


def test_the_methods_order_is_a_balanced_latin_square_by_participant_number():
    rows = balanced_latin_square(("evl", "bayes", "fixed"))
    assert len(rows) == 6 and len(set(rows)) == 6  # three methods: the square and its mirror
    for position in range(3):
        assert sorted(r[position] for r in rows) == sorted(["evl", "bayes", "fixed"] * 2)
    pairs = [(r[i], r[i + 1]) for r in rows for i in range(2)]
    assert all(pairs.count(p) == 2 for p in set(pairs))  # each method follows each other equally often
    four = balanced_latin_square(("a", "b", "c", "d"))
    assert len(four) == 4 and len({(r[i], r[i + 1]) for r in four for i in range(3)}) == 12
    assert method_order(7, ("evl", "bayes", "fixed")) == rows[1]


@pytest.mark.parametrize("text", ["Jane Doe", "jane@example.org", "Alexandra", "P 07", "07", ""])
def test_a_participant_id_that_is_not_a_pseudonym_is_refused(text):
    with pytest.raises(InvalidParameterError, match="pseudonym"):
        check_participant_id(text)


def test_a_pseudonym_gives_the_participants_number():
    assert check_participant_id("P07") == ("P07", 7) and check_participant_id("s12")[1] == 12


@pytest.mark.parametrize(
    "argv, phrases",
    [
        (["train", "--human", "joystick"], ["Unknown input 'joystick'", "udp:PORT"]),
        (["participant", "--id", "Jane Doe", "--input", "udp:0"], ["looks like a name", "P07"]),
        (["participant", "--id", "jd@example.org", "--input", "udp:0"], ["e-mail", "pseudonym"]),
    ],
)
def test_bad_live_arguments_end_with_one_line_and_write_nothing(argv, phrases, tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = twin_cli([*argv, "--out", str(out)], capsys)
    assert_one_error_line(code, err, argv[0], *phrases)
    assert not out.exists()


@pytest.mark.slow
def test_a_busy_udp_port_ends_with_one_line_and_writes_nothing(tmp_path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        out = tmp_path / "out"
        code, _, err = twin_cli(["train", "--human", f"udp:127.0.0.1:{port}", "--out", str(out)], capsys)
    assert_one_error_line(code, err, "train", f"Cannot listen for UDP on 127.0.0.1:{port}")
    assert not out.exists()


@pytest.mark.slow
def test_a_study_folder_of_another_board_is_refused_and_left_as_it_was(tmp_path, capsys):
    from learning.study.participants import ParticipantStudyConfig, open_study

    open_study(tmp_path, ParticipantStudyConfig("walled"))
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    code, _, err = twin_cli(
        ["participant", "--id", "P01", "--board", "open", "--input", "udp:127.0.0.1:0", "--out", str(tmp_path)], capsys
    )
    assert_one_error_line(code, err, "participant", "another configuration", 'board: "open" here, "walled" there')
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_the_bench_measures_the_wait_between_the_episodes_of_a_live_session():
    from learning.bench import bench_live

    figures = bench_live(iterations=2, steps=40)
    assert isinstance(figures["live_update_wait_s"], float) and figures["live_update_wait_s"] > 0.0


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_the_participant_s_page_shows_the_status_and_nothing_of_the_robot_s_reward_the_experimenter_s_everything(tmp_path):
    import argparse

    from cli.commands.common import session_viewer
    from twin.humans import make_subject
    from twin.viewer import MeshcatConnection

    args = argparse.Namespace(
        meshcat=True, meshcat_url=None, meshcat_host="127.0.0.1", keep_open=False, no_reward_overlay=False,
        no_goal_overlay=False, no_hud=False, no_trail=False, no_force_arrow=False, experimenter_page=True,
    )  # fmt: skip
    config = SessionConfig("walled", "evl", 0, iterations=2, steps=30, validation_steps=30)
    page = Page()

    def drawn(url: str) -> set[str]:
        with MeshcatConnection(url) as watcher:
            return {c["path"] for c in watcher.scene_commands() if c["type"] == "set_object"}

    with session_viewer(args, participant=True) as factory:
        session = LiveSession(config, tmp_path, make_subject(0, "walled"),
                              LiveOptions(screen=StatusScreen(None, (page,)), viewer_factory=factory))  # fmt: skip
        assert session.run().finished
        pages = factory.keywords["options"].zmq_url, factory.keywords["other_options"].zmq_url
        paths, experimenter = drawn(pages[0]), drawn(pages[1])
    assert any(p.endswith("twin_page/status") for p in paths), "the session's status is on the page"
    assert any("learning" in t for t in page.texts)
    hidden = [p for p in paths if "reward_map" in p or "goal" in p or p.endswith("twin_hud")]
    assert not hidden, "the participant sees no reward map, no goal, no commands"
    assert any(p.endswith("ball") or "/ball" in p for p in paths), "the board and the ball are drawn"
    shown = [p for p in experimenter if "reward_map" in p or p.endswith("twin_hud")]
    assert len(shown) == 2, "the experimenter's page shows the reward map and the heads-up line"


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_rehearsal_between_episodes_fills_the_progress_bar_and_the_next_wait_has_an_estimate(tmp_path):
    from learning.agent.ppo import PPOConfig
    from twin.humans import make_subject

    config = SessionConfig("walled", "evl", 0, iterations=3, steps=200, validation_steps=20, rehearsal_steps=128,
                           ppo=PPOConfig(n_steps=64, batch_size=32))  # fmt: skip
    screen = StatusScreen(None)
    result = LiveSession(config, tmp_path, make_subject(0, "walled"), LiveOptions(screen=screen)).run()
    rows = result.record["iterations"]
    assert result.finished and all(row["rehearsal_steps"] >= 128 for row in rows if not row["stopped"])
    learning = [s for s in screen.shown if s.phase == "learning"]
    assert max(s.progress for s in learning) == 1.0
    estimates = [s.estimate_s for s in learning if math.isfinite(s.estimate_s)]
    assert estimates and all(e > 0 for e in estimates), "a wait after the first rehearsal says how long"
    assert all(not math.isfinite(s.estimate_s) for s in learning if s.episode == 1)


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_participant_meets_every_method_in_their_row_and_the_study_reads_as_an_experiment(tmp_path, capsys):
    np.save(tmp_path / "pattern.npy", np.column_stack([np.linspace(-0.5, 0.5, 40), np.zeros(40)]))
    out = tmp_path / "study"
    argv = ["participant", "--id", "P01", "--board", "walled", "--input", "udp:127.0.0.1:0", "--iterations", "1",
            "--steps", "20", "--out", str(out)]  # fmt: skip
    code, stdout, stderr = driven_by_udp(argv, tmp_path / "pattern.npy", timeout=200)
    assert code == 0, stderr
    assert "participant P01 finished all 3 parts; 3 sessions" in stdout
    order = list(method_order(1, ("evl", "bayes", "fixed")))
    assert json.loads((out / "participants.json").read_text()) == {"P01": {"number": 1, "order": order}}
    results = json.loads((out / "results.json").read_text())
    sessions = {s["config"]["method"]: s for s in results["sessions"]}
    assert sorted(sessions) == ["bayes", "evl", "fixed"]
    assert [sessions[m]["part"] for m in order] == [1, 2, 3] and all(s["participant"] == "P01" for s in sessions.values())
    assert all(s["config"]["subject"] == 1 and s["validation"]["steps"] == 20 for s in sessions.values())
    assert (out / "table.md").is_file()
    code, table, err = twin_cli(["compare", str(out / "results.json")], capsys)
    assert code == 0 and "evl" in table, err
    # The same command on a finished participant runs nothing again.
    again = subprocess.run([sys.executable, "-m", "cli.main", *argv], capture_output=True, text=True,
                           stdin=subprocess.DEVNULL, cwd=ROOT, timeout=120)  # fmt: skip
    assert again.returncode == 0 and "finished all 3 parts" in again.stdout, again.stderr
    assert json.loads((out / "results.json").read_text())["sessions"] == results["sessions"]


class FlakySender(Sender):
    """A UDP sender that speaks for ``on`` seconds, then is silent for ``off``, again and again."""

    def __init__(self, address, on: float = 0.3, off: float = 0.4) -> None:
        super().__init__(address, lambda t: (0.3, -0.2), rate_hz=50)
        self.on, self.off = on, off

    def _run(self) -> None:
        from control.teleop import encode_command

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            start, seq = time.monotonic(), 0
            while not self.stop.is_set():
                if (time.monotonic() - start) % (self.on + self.off) < self.on:
                    sock.sendto(encode_command(seq, 0.3, -0.2), self.address)
                    seq += 1
                self.stop.wait(1.0 / self.rate_hz)


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_flaky_sender_pauses_the_session_after_three_lost_episodes_in_a_row_saying_why(tmp_path):
    config = SessionConfig("walled", "evl", 2, iterations=5, steps=24, validation_steps=24)
    page = Page()
    human = UdpHuman(0)
    try:
        with FlakySender(human.address):
            result = LiveSession(config, tmp_path, human, LiveOptions(screen=StatusScreen(None, (page,)))).run()
    finally:
        human.close()
    assert result.paused and not result.finished and not (tmp_path / "session.json").exists()
    assert f"in {MAX_LOST_IN_A_ROW} episodes in a row" in result.reason
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert not progress["iterations"] and len(progress["discarded"]) == MAX_LOST_IN_A_ROW
    for row in progress["discarded"]:
        assert row["discarded"] == "input lost"
        assert f"{row['input_lost_steps']} of 24 steps without input" in row["why"] and "no buttons" in row["why"]
    assert result.reason in page.texts[-1] and "paused at episode 1 of 5" in page.texts[-1]
    assert result.reason in live_summary(result)


def test_pausing_in_the_first_training_episode_says_so_not_the_validation(tmp_path):
    result, page = keyboard_session(tmp_path, [("episode 1 of 3: press SPACE", b" "), ("episode 1 of 3 |", b"q")])
    assert result.paused and result.stopped_by == "q pressed"
    assert page.texts[-1].startswith("paused at episode 1 of 3") and "validation" not in page.texts[-1]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig, code, last", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
@pytest.mark.slow
def test_a_signal_pausing_a_live_train_exits_as_twin_run_does_and_keeps_the_folder(sig, code, last, tmp_path):
    out = tmp_path / "session"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "train", "--human", "udp:127.0.0.1:0", "--board", "walled",
         "--iterations", "3", "--steps", "400", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        port = int(re.search(r"udp 127\.0\.0\.1:(\d+)", proc.stdout.readline()).group(1))
        with Sender(("127.0.0.1", port), lambda t: (0.3, -0.2), rate_hz=50):
            deadline = time.monotonic() + 60
            while not list(out.glob("reward_maps/map_0000.npz")) and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(1.0)
            proc.send_signal(sig)
            stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == code, stderr
    assert "paused after 0 training episodes" in stdout and stderr.strip().splitlines()[-1] == f"twin train: {last}"
    progress = json.loads((out / "progress.json").read_text())  # the same command continues
    assert progress["iterations"] == [] and not progress["training_done"]


@pytest.mark.slow
def test_a_write_refused_after_an_episode_then_a_resume_lists_every_finished_episode(tmp_path, monkeypatch):
    import learning.study.session_folder as session_module
    from twin.errors import OutputWriteError

    config = SessionConfig("walled", "evl", 2, iterations=3, steps=24, validation_steps=24)
    save = session_module.save_reward_map

    def disk_full_at_the_second_episode_s_map(path, *args, **kwargs):
        if Path(path).name == "map_0002.npz":
            raise OutputWriteError(f"Reward map {path}: no space left on device")
        return save(path, *args, **kwargs)

    monkeypatch.setattr(session_module, "save_reward_map", disk_full_at_the_second_episode_s_map)
    with pytest.raises(OutputWriteError):
        LiveSession(config, tmp_path, make_subject(2, "walled", 0)).run()
    monkeypatch.setattr(session_module, "save_reward_map", save)  # space freed
    result = LiveSession(config, tmp_path, make_subject(2, "walled", 0)).run()
    assert result.finished
    record = json.loads((tmp_path / "session.json").read_text())
    listed = sorted(row["recording"] for row in (*record["iterations"], *record["discarded"]))
    recorded = sorted(f"recordings/{p.name}" for p in (tmp_path / "recordings").glob("*.npz"))
    assert listed == recorded and len(record["iterations"]) == 3
    [lost] = record["discarded"]
    assert lost["recording"] == "recordings/episode_0001.npz" and lost["discarded"] == "interrupted"
    assert "a write failed" in lost["why"]
