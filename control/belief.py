"""How a simulated subject specifies its goal: a belief over candidate targets.

The candidates are the cells of a grid over the ball's reachable extent. The subject only
ever considers cells in its general region, and at first considers all of them alike.
Each control step it feels how good the ball's current place is (its private comfort,
less the effort and the disagreement it takes to be there) and folds that into a running
value of the cells around the ball, weighted by the time the ball spends there:

    experience_i += k_i dt,    value_i += k_i dt / (experience_i + prior_weight) * (g - value_i)

with ``k_i`` a Gaussian kernel around the ball. A cell's score is its value plus a
familiarity bonus for places that felt acceptable and where the ball dwelt (so a partner
who keeps the ball somewhere acceptable pulls the goal there):

    score_i = value_i + familiarity_weight * log(1 + experience_i / familiarity_half)
              * sigmoid((value_i - accept_value) / 0.05)

and the belief is a Boltzmann distribution over the region whose temperature falls as
experience accumulates, so the goal turns from general to specific:

    P_i ~ membership_i * exp(score_i / temperature),
    temperature = temperature_start / (1 + total_experience / temperature_half).

Nothing decays: a good place visited long ago keeps its score, and the subject can
return to it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from control.errors import ParameterError
from control.goal import GoalRegion

_ACCEPT_SOFTNESS = 0.05  # [value units] width of the acceptability gate of the bonus
KERNEL_REACH = 3.0  # [kernel widths] beyond which one observation informs no cell


@dataclasses.dataclass(frozen=True)
class BeliefParameters:
    """Constants of :class:`GoalBelief`; see the module docstring for the formulas.

    Attributes:
        spacing: Grid spacing of the candidate targets [m].
        kernel_width: Width of the place a single ball position informs [m].
        prior_value: Value of a place not yet experienced (comfort units, 0..1).
        prior_weight: How many seconds of experience the prior value counts as [s].
        accept_value: Value from which a place feels acceptable.
        familiarity_weight: Score bonus of a familiar acceptable place per e-fold of its
            dwell time; it keeps growing, so the most familiar place wins in the end.
        familiarity_half: Dwell time at which the bonus starts to count [s].
        temperature_start: Temperature of the belief before any experience.
        temperature_half: Experience that halves the temperature [s].
    """

    spacing: float = 0.02
    kernel_width: float = 0.02
    prior_value: float = 0.7
    prior_weight: float = 0.5
    accept_value: float = 0.6
    familiarity_weight: float = 0.15
    familiarity_half: float = 2.0
    temperature_start: float = 0.3
    temperature_half: float = 20.0


class GoalBelief:
    """A subject's belief over where it wants the ball, grown from experience.

    Args:
        region: The general goal; candidates outside it get no probability.
        extent: [[x_min, x_max], [y_min, y_max]] of the candidate grid [m].
        parameters: Constants of the update and the distribution.
    """

    def __init__(
        self, region: GoalRegion, extent: np.ndarray, parameters: BeliefParameters
    ) -> None:
        self.parameters = parameters
        extent = np.asarray(extent, dtype=float)
        self.axes = [np.arange(lo, hi + 1e-9, parameters.spacing) for lo, hi in extent]
        gx, gy = np.meshgrid(*self.axes, indexing="ij")
        self.shape = gx.shape
        self.cells = np.stack([gx.ravel(), gy.ravel()], axis=-1)
        self.membership = region.membership(self.cells)
        keep = self.membership >= 0.5
        if not np.any(keep):
            raise ParameterError(f"The region {region} holds no cell of the grid over {extent.tolist()}.")
        self.membership = np.where(keep, self.membership, 0.0)
        self.value = np.full(len(self.cells), parameters.prior_value)
        self.experience = np.zeros(len(self.cells))
        self.total_experience = 0.0
        self._inv_2w2 = 1.0 / (2.0 * parameters.kernel_width**2)
        # The kernel is cut at KERNEL_REACH widths (weight < 1.2 %), so an observation
        # only touches the few cells around the ball.
        self._reach = KERNEL_REACH * parameters.kernel_width
        self._probabilities: np.ndarray | None = None

    def observe(self, p_board_ball: np.ndarray, goodness: float, dt: float) -> None:
        """Folds in ``dt`` [s] of the ball at ``p_board_ball`` (2,) [m] feeling ``goodness``."""
        window, kernels = [], []
        for axis, c in zip(self.axes, p_board_ball):
            lo, hi = np.searchsorted(axis, (c - self._reach, c + self._reach))
            window.append(slice(lo, hi))
            kernels.append(np.exp(-((axis[lo:hi] - c) ** 2) * self._inv_2w2))
        w = np.outer(*kernels) * dt
        experience = self.experience.reshape(self.shape)[window[0], window[1]]
        value = self.value.reshape(self.shape)[window[0], window[1]]
        experience += w
        value += w / (experience + self.parameters.prior_weight) * (goodness - value)
        self.total_experience += dt
        self._probabilities = None

    @property
    def temperature(self) -> float:
        p = self.parameters
        return p.temperature_start / (1.0 + self.total_experience / p.temperature_half)

    def scores(self) -> np.ndarray:
        """Value plus familiarity bonus of each candidate, (M,)."""
        p = self.parameters
        acceptable = 0.5 * (1.0 + np.tanh(0.5 * (self.value - p.accept_value) / _ACCEPT_SOFTNESS))
        familiar = np.log1p(self.experience / p.familiarity_half)
        return self.value + p.familiarity_weight * familiar * acceptable

    def probabilities(self) -> np.ndarray:
        """The belief over the candidates :attr:`cells`, (M,), summing to 1."""
        if self._probabilities is None:
            s = self.scores()
            inside = self.membership > 0
            z = (s - s[inside].max()) / self.temperature
            w = self.membership * np.exp(np.minimum(z, 0.0))
            self._probabilities = w / w.sum()
        return self._probabilities

    def mean(self) -> np.ndarray:
        """Expected target (x, y) [m]."""
        return self.probabilities() @ self.cells

    def spread(self) -> float:
        """Root-mean-square distance of the belief from its mean [m]: 0 for a specific goal."""
        P = self.probabilities()
        d2 = np.sum((self.cells - P @ self.cells) ** 2, axis=-1)
        return float(np.sqrt(P @ d2))

    def sample(self, random: np.random.Generator) -> np.ndarray:
        """A target drawn from the belief, jittered uniformly within its cell [m]."""
        i = random.choice(len(self.cells), p=self.probabilities())
        h = self.parameters.spacing
        return self.cells[i] + random.uniform(-0.5 * h, 0.5 * h, size=2)

    def grid(self) -> np.ndarray:
        """The belief as an image over the grid, shape (nx, ny), for plots and overlays."""
        return self.probabilities().reshape(self.shape)
