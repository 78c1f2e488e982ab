"""A simulated subject's general goal and its private comfort, on one board.

The general goal is what a subject knows before the cooperation starts (the paper's
section IV-A: "the human only knows the rough area she/he feels comfortable in"):

* walled board (environment 1): the part of the long (x) axis away from the ball's start;
* open board (environment 2): the corner area away from the open edges (section V: the
  subjects settled in the corner between the two remaining walls).

The comfort is what the subject feels when the ball is at a place: high away from walls
and open edges and near a personal preference inside the region. Only the subject reads
it; a robot partner has to infer the goal from the ball's trajectory.

All positions are of the ball's centre, (x, y) [m] in the board frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from control.board import BoardInfo
from control.errors import ParameterError

# A side is open (no wall, the ball falls off) when the ball's centre can reach the
# plate's edge; a wall keeps the centre at least about a ball radius inside it.
_OPEN_SIDE_SLACK = 0.5  # [ball radii]

# Where the general region begins, measured from the ball's start [m].
WALLED_REACH = 0.15  # walled board: this far along the long axis, toward its far end.
OPEN_CLEARANCE = 0.03  # open board: this far from the start toward the walled corner.

# Comfort never falls below this share of its peak because of the personal preference
# alone: anywhere safe in the region is tolerable, the preference only ranks places.
PREFERENCE_FLOOR = 0.5


@dataclasses.dataclass(frozen=True)
class BoardSides:
    """Where the ball's centre meets a wall or an open edge.

    Attributes:
        lower: Smallest reachable (x, y) of the ball's centre [m].
        upper: Largest reachable (x, y) [m].
        open_lower: Whether the -x / -y side is an open edge (else a wall).
        open_upper: Whether the +x / +y side is an open edge.
    """

    lower: np.ndarray
    upper: np.ndarray
    open_lower: np.ndarray
    open_upper: np.ndarray

    @classmethod
    def from_info(cls, info: BoardInfo) -> BoardSides:
        ball, plate = np.asarray(info.ball_extent), np.asarray(info.plate_extent)
        slack = _OPEN_SIDE_SLACK * info.ball_radius
        return cls(
            lower=ball[:, 0].copy(),
            upper=ball[:, 1].copy(),
            open_lower=np.abs(ball[:, 0] - plate[:, 0]) < slack,
            open_upper=np.abs(ball[:, 1] - plate[:, 1]) < slack,
        )

    @property
    def has_open_edge(self) -> bool:
        return bool(np.any(self.open_lower) or np.any(self.open_upper))

    def distances(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance [m] from positions ``p`` (..., 2) to the nearest wall and open edge.

        A board without walls (or without open edges) gives ``inf`` for that kind.
        """
        p = np.asarray(p, dtype=float)
        # Room to each side, ordered (-x, -y, +x, +y), and which of those are open.
        room = np.concatenate([p - self.lower, self.upper - p], axis=-1)
        is_open = np.concatenate([self.open_lower, self.open_upper])
        wall = np.where(is_open, np.inf, room).min(axis=-1)
        edge = np.where(is_open, room, np.inf).min(axis=-1)
        return wall, edge


@dataclasses.dataclass(frozen=True)
class GoalRegion:
    """A box of the board, the subject's general goal.

    Attributes:
        lower: (x, y) [m] of the box's lower corner.
        upper: (x, y) [m] of the box's upper corner.
        softness: Width of the box's soft boundary in :meth:`membership` [m].
    """

    lower: np.ndarray
    upper: np.ndarray
    softness: float = 0.01

    def __post_init__(self) -> None:
        if not np.all(np.asarray(self.upper) > np.asarray(self.lower)):
            raise ParameterError(f"A region needs upper > lower, got {self.lower} and {self.upper}.")

    @classmethod
    def for_board(cls, info: BoardInfo) -> GoalRegion:
        """The general goal on a board, from where its walls and open edges are."""
        sides = BoardSides.from_info(info)
        start = np.asarray(info.p_board_ball_start[:2], dtype=float)
        lower, upper = sides.lower.copy(), sides.upper.copy()
        if sides.has_open_edge:
            # Toward the corner the walls enclose: back off from every open edge.
            upper = np.where(sides.open_upper, start - OPEN_CLEARANCE, upper)
            lower = np.where(sides.open_lower, start + OPEN_CLEARANCE, lower)
        else:
            axis = int(np.argmax(sides.upper - sides.lower))
            if start[axis] - sides.lower[axis] >= sides.upper[axis] - start[axis]:
                upper[axis] = start[axis] - WALLED_REACH
            else:
                lower[axis] = start[axis] + WALLED_REACH
        return cls(lower=lower, upper=upper)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.lower) + np.asarray(self.upper))

    def contains(self, p: np.ndarray) -> np.ndarray:
        """Whether positions ``p`` (..., 2) [m] lie inside the box."""
        p = np.asarray(p, dtype=float)
        return np.all((p >= self.lower) & (p <= self.upper), axis=-1)

    def membership(self, p: np.ndarray) -> np.ndarray:
        """Soft membership in [0, 1] of positions ``p`` (..., 2) [m]; 0.5 on the boundary."""
        p = np.asarray(p, dtype=float)
        k = 0.5 / self.softness
        # A product of logistic steps, sigmoid(z) = (1 + tanh(z / 2)) / 2, per side.
        m = (1.0 + np.tanh(k * (p - self.lower))) * (1.0 + np.tanh(k * (self.upper - p)))
        return 0.0625 * m[..., 0] * m[..., 1]


# Candidate places keep to the inner part of the region (as fractions of its size): at its
# boundary a wall or the region's own edge would take their comfort away.
CANDIDATE_INNER = (0.2, 0.8)
CANDIDATE_SEPARATION = 0.06  # [m] two candidate places of one subject are at least this far apart
_CANDIDATE_TRIES = 200


def candidate_places(
    region: GoalRegion, favourite: np.ndarray, count: int, random: np.random.Generator
) -> np.ndarray:
    """The general goal's candidate places, (K, 2) [m]: ``favourite`` first, then up to
    ``count - 1`` rivals drawn uniformly over the region's inner part, each at least
    :data:`CANDIDATE_SEPARATION` from the others (fewer if the region has no room)."""
    lower, upper = np.asarray(region.lower), np.asarray(region.upper)
    lo = lower + CANDIDATE_INNER[0] * (upper - lower)
    hi = lower + CANDIDATE_INNER[1] * (upper - lower)
    places = [np.asarray(favourite, dtype=float)]
    for _ in range(_CANDIDATE_TRIES):
        if len(places) >= count:
            break
        p = random.uniform(lo, hi)
        if min(np.hypot(*(p - q)) for q in places) >= CANDIDATE_SEPARATION:
            places.append(p)
    return np.array(places)


@dataclasses.dataclass(frozen=True)
class Comfort:
    """A subject's private comfort over the board, in [0, 1].

    ``comfort(p) = region(p) * safe_wall(p) * safe_edge(p) * preference(p)`` with
    ``safe = 1 - exp(-distance / margin)`` for walls and for open edges, and
    ``preference = floor + (1 - floor) * max_k appeal_k exp(-|p - place_k|^2 / (2 width^2))``
    over the general goal's candidate places (the paper's "general goal": two or three
    places the person could settle at, not one point).

    Attributes:
        region: The general goal; comfort fades to 0 outside it.
        sides: Walls and open edges of the board.
        places: The candidate places (K, 2) [m]; the first is the favourite.
        appeal: How much each place appeals (K,), 1 for the favourite.
        preference_width: How far a place's appeal reaches [m].
        wall_margin: Distance from a wall at which 63 % of the comfort is back [m].
        edge_margin: The same for an open edge [m]; people fear edges more than walls.
    """

    region: GoalRegion
    sides: BoardSides
    places: np.ndarray
    appeal: np.ndarray
    preference_width: float
    wall_margin: float
    edge_margin: float

    @property
    def preferred(self) -> np.ndarray:
        """The favourite place (x, y) [m]."""
        return np.asarray(self.places)[0]

    def safety(self, p: np.ndarray) -> np.ndarray:
        """How safe positions ``p`` (..., 2) [m] feel, in [0, 1]: away from walls and edges."""
        wall, edge = self.sides.distances(np.asarray(p, dtype=float))
        return (1.0 - np.exp(-np.maximum(wall, 0.0) / self.wall_margin)) * (
            1.0 - np.exp(-np.maximum(edge, 0.0) / self.edge_margin)
        )

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        d = p[..., None, :] - np.asarray(self.places)
        d2 = d[..., 0] ** 2 + d[..., 1] ** 2
        bump = np.max(np.asarray(self.appeal) * np.exp(-d2 / (2.0 * self.preference_width**2)), axis=-1)
        preference = PREFERENCE_FLOOR + (1.0 - PREFERENCE_FLOOR) * bump
        return self.region.membership(p) * self.safety(p) * preference
