"""A study with people: each participant cooperates with every method, in a balanced order.

A participant is known by a pseudonym only (``P07``: letters, then their number); the
number picks their row of a balanced Latin square over the methods (Williams' design:
each method comes first equally often, and each follows each other equally often), so
order effects (learning the task, tiring) spread evenly over the methods.

The study folder has the layout of ``twin experiment`` (:mod:`learning.study.experiment`),
so ``twin compare``, the pooled tables, the figures and ``scripts/study_summary.py`` take
people and simulated subjects alike::

    study.json                                  the study's configuration (written first)
    participants.json                           pseudonym -> number, method order
    sessions/{board}/{method}/subject_NN/       one live session each (learning.study.live)
    results.json, table.md, figures/            over every finished session, all participants

A participant who left part-way continues where they stopped: finished sessions are
kept, a paused one continues from its folder.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

from learning.errors import InvalidParameterError, StudyFolderError
from learning.study.experiment import markdown_table, session_dir, summarize
from learning.study.folder import STUDY_FILE, check_folder, claim_folder, finished_session
from learning.evl.reward import METHODS
from learning.study.session import SessionConfig, StudySchedule
from twin.outputs import write_atomic, write_json_atomic
from twin.scene import check_board

PARTICIPANTS_FILE = "participants.json"
PSEUDONYM = re.compile(r"[A-Za-z]{1,4}([0-9]{1,4})")  # ASCII: "P٠٧" is no participant 7


def check_participant_id(text: str) -> tuple[str, int]:
    """The pseudonym and the participant's number (``"P07"`` -> ``("P07", 7)``).

    Raises:
        InvalidParameterError: If ``text`` is not letters then a number (a name, an
            e-mail address: the study stores no personal data).
    """
    match = PSEUDONYM.fullmatch(text)
    if match is None:
        looks = "an e-mail address" if "@" in text else "a name" if re.search(r"\s|[A-Za-z]{5,}", text) else "no pseudonym"
        raise InvalidParameterError(
            f"Participant id {text!r} looks like {looks}; give a pseudonym: 1-4 letters, then the "
            f"participant's number (e.g. P07). No personal data is stored."
        )
    return text, int(match.group(1))


def balanced_latin_square(methods: tuple[str, ...]) -> list[tuple[str, ...]]:
    """Williams' balanced Latin square of ``methods``: n rows for even n, 2n for odd n."""
    n = len(methods)
    first = [0]
    low, high = 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(j + i) % n for j in first] for i in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return [tuple(methods[j] for j in row) for row in rows]


def method_order(number: int, methods: tuple[str, ...]) -> tuple[str, ...]:
    """Participant ``number``'s order of the methods (their row of the square)."""
    rows = balanced_latin_square(methods)
    return rows[number % len(rows)]


@dataclasses.dataclass(frozen=True)
class ParticipantStudyConfig(StudySchedule):
    """What every participant of a study runs (one board, every method).

    Attributes:
        board: The board.
        methods: The methods each participant meets, each of :data:`METHODS`.
        iterations, steps, validation_steps, seed, goal_frame, goal_step, climb_from, policies,
        posterior_memory, rehearsal_steps, reward_shape: The schedule of every session
            (:class:`learning.study.session.StudySchedule`).
    """

    board: str
    methods: tuple[str, ...] = METHODS

    def __post_init__(self) -> None:
        check_board(self.board)
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise InvalidParameterError(
                f"A study needs each method once; got {' '.join(self.methods) or 'none'}. Valid methods: {', '.join(sorted(METHODS))}."
            )
        self.session(self.methods[0], 0)  # checks the rest

    def session(self, method: str, number: int) -> SessionConfig:
        """Participant ``number``'s session with ``method``."""
        return self.session_config(self.board, method, number)


def open_study(out: str | Path, config: ParticipantStudyConfig) -> bool:
    """Checks ``out`` (new, empty, or this study's folder) and claims it; True if it held
    the study already.

    Raises:
        StudyFolderError: If ``out`` holds another study (another board: the message names
            each differing field) or other files.
    """
    resumed = check_folder(out, STUDY_FILE, config)
    claim_folder(out, STUDY_FILE, config)
    return resumed


def check_study(out: str | Path, config: ParticipantStudyConfig) -> None:
    """:func:`open_study`'s checks, writing nothing."""
    check_folder(out, STUDY_FILE, config)


def register_participant(out: Path, pseudonym: str, number: int, methods: tuple[str, ...]) -> tuple[str, ...]:
    """Records the participant (their number and order) in ``participants.json``; returns the order.

    Raises:
        StudyFolderError: If another pseudonym has the same number.
    """
    path = out / PARTICIPANTS_FILE
    known: dict[str, Any] = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    check_participant_number(known, pseudonym, number)
    order = method_order(number, methods)
    known[pseudonym] = {"number": number, "order": list(order)}
    write_json_atomic(path, known)
    return order


def check_participant_number(known: dict[str, Any], pseudonym: str, number: int) -> None:
    for other, entry in known.items():
        if other != pseudonym and entry["number"] == number:
            raise StudyFolderError(
                f"Participant number {number} is {other!r} in this study already; give {pseudonym!r} "
                f"another number (the number picks the method order and the session folders)."
            )


def known_participants(out: Path) -> dict[str, Any]:
    path = out / PARTICIPANTS_FILE
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


def write_study_results(out: Path, config: ParticipantStudyConfig) -> dict[str, Any]:
    """``results.json``, ``table.md`` and the figures over every finished session."""
    from learning.study.figures import draw_figures

    sessions = []
    for entry in known_participants(out).values():
        for method in config.methods:
            session = finished_session(session_dir(out, config.session(method, entry["number"])),
                                       config.session(method, entry["number"]))
            if session is not None:
                sessions.append(session)
    sessions.sort(key=lambda r: (r["config"]["board"], r["config"]["method"], r["config"]["subject"]))
    summary = summarize(sessions)
    # The figures read the boards of an experiment's configuration.
    report = {"config": {**dataclasses.asdict(config), "boards": [config.board]}, "participants": len(known_participants(out)),
              **summary, "sessions": sessions}
    write_json_atomic(out / "results.json", report)
    write_atomic(out / "table.md", markdown_table(summary, paper=False).encode("utf-8"))
    if sessions:
        draw_figures(report, out, out / "figures")
    return report
