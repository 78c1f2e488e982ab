"""The registry of human partners: a partner by name, for a board of the twin.

The humans themselves live in ``control/`` (:class:`control.human.Human`, the simulated
subject in ``control/subject.py``); building one for a board needs the board's scene,
which is the twin's, so the registry lives here.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from control.errors import InputError, ParameterError, UnknownNameError
from control.human import Human, LevelHuman, ScriptedHuman
from control.subject import SimulatedHuman
from control.traits import Traits
from twin.scene import load_model


def _sine_human(seed: int | None, board: str | None) -> Human:
    """A scripted human that rocks the board about both axes (for demos and tests)."""
    return ScriptedHuman(lambda t: np.array([0.6 * np.sin(0.8 * t), 0.6 * np.sin(0.5 * t + 1.0)]))


def _subject(seed: int | None, board: str | None) -> Human:
    """Simulated subject number ``seed`` (:func:`make_subject`); it needs its board."""
    if board is None:
        raise InputError("The simulated subject needs the board it holds; pass board='walled' or 'open'.")
    return make_subject(0 if seed is None else seed, board)


# Factories take (seed, board): the seed picks the partner, the board is the one it holds.
HUMANS: dict[str, Callable[[int | None, str | None], Human]] = {
    "level": lambda seed, board: LevelHuman(),
    "sine": _sine_human,
    "subject": _subject,
}


def make_human(name: str, seed: int | None = None, board: str | None = None) -> Human:
    """A human partner by name; see :data:`HUMANS`.

    Args:
        name: One of :data:`HUMANS`.
        seed: Picks the partner (for ``"subject"``: the subject's index).
        board: The board it holds; the simulated subject needs it.

    Raises:
        UnknownNameError: naming the valid partners.
    """
    if name not in HUMANS:
        raise UnknownNameError("human", name, HUMANS)
    return HUMANS[name](seed, board)


def make_subject(index: int, board: str, seed: int = 0) -> SimulatedHuman:
    """Subject number ``index`` of the population drawn with ``seed``, on ``board``.

    Raises:
        UnknownNameError: (a ValueError) if ``board`` is not a known board.
    """
    if not (isinstance(index, (int, np.integer)) and index >= 0):
        raise ParameterError(f"A subject's index must be an integer >= 0, got {index!r}.")
    _, info = load_model(board)
    entropy = (int(seed), int(index))
    traits = Traits.draw(np.random.default_rng(np.random.SeedSequence(entropy)))
    return SimulatedHuman(info, traits, entropy)


def population(n: int, seed: int, board: str = "open") -> list[SimulatedHuman]:
    """``n`` distinct subjects (the paper had 15), each deterministic given ``seed``."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ParameterError(f"n must be a positive integer, got {n!r}.")
    return [make_subject(i, board, seed) for i in range(n)]
