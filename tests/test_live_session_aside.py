"""A live session names every recording it made: paused and re-recorded episodes kept aside."""

from __future__ import annotations

import json
import math
import shutil
import socket
import struct
import threading
from pathlib import Path

import pytest

from control.teleop import encode_command
from control.teleop.protocol import MAGIC
from cli.commands.live_session import live_summary
from control.teleop.udp import UdpHuman
from learning.study.live import LiveOptions, LiveSession
from learning.study.session import SessionConfig
from test_live_session import Page, keyboard_session
from test_teleop import Sender, wait_until
from twin.recording import read_episode
from twin.realtime.episode_status import RERECORD_KEYS, StatusScreen

VALIDATION_PROMPT = "validation episode: press SPACE"


def named_recordings(record: dict) -> list[str]:
    """Every recording a session.json (or progress.json) names, in its lists."""
    rows = [*record["iterations"], *record["discarded"], *record["validation_aside"]]
    if "validation" in record:
        rows.append(record["validation"])
    return sorted(row["recording"] for row in rows)


def recorded_files(folder: Path) -> list[str]:
    """Every recording under the session's recordings/ and validation/, sub-folders too."""
    return sorted(p.relative_to(folder).as_posix() for sub in ("recordings", "validation") for p in (folder / sub).rglob("*.npz"))


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_a_paused_validation_is_stored_with_its_own_flag_set_aside_and_counted_once_after_the_resume(tmp_path):
    result, page = keyboard_session(tmp_path, [
        ("episode 1 of 3: press SPACE", b" "),
        ("episode 1 of 3 |", b"g"),  # done: the validation follows
        (VALIDATION_PROMPT, b" "),
        ("validation episode |", b"q"),  # paused in the validation
    ])  # fmt: skip
    assert result.paused and not page.actions, page.texts
    assert not list((tmp_path / "validation").glob("*.npz")), "a reader of validation/*.npz meets no paused one"
    progress = json.loads((tmp_path / "progress.json").read_text())
    [aside] = progress["validation_aside"]
    assert aside["recording"] == "validation/aside/episode_0000.npz" and aside["set_aside"] == "paused"
    paused = read_episode(tmp_path / aside["recording"])
    assert paused.meta["paused"] and not paused.meta["stopped"] and not paused.meta["re_record"]
    assert paused.meta["version"] == 2 and paused.meta["steps_run"] < 40
    done = read_episode(tmp_path / progress["iterations"][0]["recording"])
    assert done.meta["stopped"] and not done.meta["paused"], "'done' keeps the flag stopped"

    # A validation left in validation/ by a run that ended before its session.json was written.
    shutil.copy(tmp_path / aside["recording"], tmp_path / "validation" / "episode_0000.npz")
    result, page = keyboard_session(tmp_path, [(VALIDATION_PROMPT, b" ")])
    assert result.finished, page.texts
    record = json.loads((tmp_path / "session.json").read_text())
    assert record["validation"]["recording"] == "validation/episode_0000.npz" and record["validation"]["steps"] == 40
    assert [(row["set_aside"], row["recording"]) for row in record["validation_aside"]] == [
        ("paused", "validation/aside/episode_0000.npz"), ("interrupted", "validation/aside/episode_0001.npz")]
    assert len(list((tmp_path / "validation").glob("*.npz"))) == 1
    assert named_recordings(record) == recorded_files(tmp_path), "session.json names every recording, each once"


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_r_discards_the_episode_in_play_keeps_it_aside_and_plays_it_again(tmp_path):
    result, page = keyboard_session(tmp_path, [
        ("episode 1 of 3: press SPACE", b" "),
        ("episode 1 of 3 |", b"r"),  # re-record the first episode
        ("episode 1 of 3: press SPACE", b" "),  # it is played again, to its end
        ("episode 2 of 3: press SPACE", b"g"),  # the last one was the last: the validation
        (VALIDATION_PROMPT, b" "),
        ("validation episode |", b"R"),  # re-record the validation
        (VALIDATION_PROMPT, b" "),
    ])  # fmt: skip
    assert result.finished and not page.actions, page.texts
    assert any(RERECORD_KEYS in t for t in page.texts), "the person is told the key"
    record = json.loads((tmp_path / "session.json").read_text())
    [learned] = record["iterations"]
    assert learned["steps"] == 400 and learned["recording"] == "recordings/episode_0001.npz"
    [again] = record["discarded"]
    assert again["discarded"] == "re-recorded" and "R (or the gamepad's X)" in again["why"]
    assert again["recording"] == "recordings/episode_0000.npz" and again["steps"] < 400 and not again["stopped"]
    assert read_episode(tmp_path / again["recording"]).meta["re_record"]
    [aside] = record["validation_aside"]
    assert aside["set_aside"] == "re-recorded" and aside["recording"] == "validation/aside/episode_0000.npz"
    assert read_episode(tmp_path / aside["recording"]).meta["re_record"]
    assert record["validation"]["steps"] == 40 and record["stopped_at"] == 1
    assert named_recordings(record) == recorded_files(tmp_path)


class JunkSender(Sender):
    """A sender at 50 Hz whose every command comes with a datagram 3 bytes short."""

    def _run(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            seq = 0
            while not self.stop.is_set():
                sock.sendto(encode_command(seq, 0.3, -0.2), self.address)
                sock.sendto(encode_command(seq, 0.3, -0.2)[:13], self.address)
                seq += 1
                self.stop.wait(1.0 / self.rate_hz)


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_udp_session_keeps_the_datagrams_counts_per_episode_and_in_total(tmp_path):
    config = SessionConfig("walled", "evl", 0, iterations=1, steps=20, validation_steps=20)
    human = UdpHuman(0)
    try:
        with JunkSender(human.address, lambda t: (0.3, -0.2), rate_hz=50):
            result = LiveSession(config, tmp_path, human, LiveOptions(screen=StatusScreen(None, (Page(),)))).run()
    finally:
        human.close()
    assert result.finished
    record = json.loads((tmp_path / "session.json").read_text())
    rows = [*record["iterations"], record["validation"]]
    for row in rows:
        counts = row["datagrams"]
        assert counts["accepted"] > 10 and counts["size"] > 10, counts  # 1 s at 50 Hz of each
        assert counts["received"] == sum(v for k, v in counts.items() if k not in ("received", "kernel_dropped"))
        assert counts["kernel_dropped"] >= 0  # Linux reports it
    assert "datagrams dropped (" in live_summary(result) and " malformed or stale, " in live_summary(result)
    total = record["datagrams"]  # the episodes' and the waits between them
    for name in ("received", "accepted", "size"):
        assert sum(row["datagrams"][name] for row in rows) < total[name] <= human.counts()[name]


@pytest.mark.timeout(30)
def test_the_kernel_s_drops_and_the_malformed_datagrams_add_up_to_what_was_sent():
    class Stalled(UdpHuman):
        """A UDP input whose reader waits for ``go``: the socket's buffer fills meanwhile."""

        def __init__(self) -> None:
            self.go = threading.Event()
            super().__init__(0)

        def on_readable(self) -> None:
            self.go.wait()
            super().on_readable()

    human = Stalled()
    sent = 0
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:

            def send(packet: bytes) -> None:
                nonlocal sent
                sock.sendto(packet, human.address)
                sent += 1

            for _ in range(5000):  # far more than a default receive buffer holds
                send(encode_command(sent, 0.1, 0.1))
            human.go.set()
            # The kernel stamps its count on the datagrams queued after a drop: send until one is read.
            assert wait_until(lambda: send(encode_command(sent, 0.1, 0.1)) or human.kernel_dropped)
            assert wait_until(lambda: human.received + human.kernel_dropped == sent)
            send(struct.pack("<4sIff", MAGIC, sent, math.nan, 0.0))
            assert wait_until(lambda: human.dropped["not_finite"] == 1)
        counts = human.counts()
    finally:
        human.close()
    assert counts["kernel_dropped"] > 0, "the stalled reader made the kernel drop some"
    assert counts["received"] + counts["kernel_dropped"] == sent, counts
    assert counts["accepted"] == counts["received"] - 1 and "dropped by the kernel" in human.status()
