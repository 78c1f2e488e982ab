"""Evolutionary Value Learning: the per-episode reward update of Algorithm 1 (lines 5-9).

After each episode the model remembers the episode's ball trajectory (with at most
``memory`` earlier ones, the oldest forgotten first), updates the SMBI posterior from
the newest ``posterior_memory`` + 1 remembered episodes (line 5, warm-started from the
previous posterior; by default the latest episode alone, the paper's Bayes), the guidance
features H1-H4 over all remembered episodes (line 8, "evl" only) and the evolving reward
(line 9)::

    model = EvlModel(StateGrid.from_extent(meta["board_extent"]))
    reward = model.reward                 # before any episode: the prior
    reward = model.update(trajectory, dt=0.05)
    r = reward(states)                    # (N, 2) [m] -> (N,)

The prior is centred on the grid's middle; give the board's ball start instead with
``EvlModel(grid, smbi=Smbi(grid, prior_center=start))``.

Each episode is binned and summarised once when it arrives, so an update costs one
posterior fit on the grid plus the pooled derivative densities of H3 and H4.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from learning.errors import InvalidParameterError
from learning.evl.features import EpisodeEvidence, GuidanceFeatures
from learning.evl.grid import StateGrid, as_states
from learning.evl.reward import RewardMap, RewardWeights, check_method, evolving_reward
from learning.evl.smbi import GoalPosterior, Smbi


def check_posterior_memory(posterior_memory: int | None, memory: int) -> None:
    """Raises InvalidParameterError unless ``posterior_memory`` is None or in [0, ``memory``]."""
    if posterior_memory is not None and not 0 <= int(posterior_memory) <= int(memory):
        raise InvalidParameterError(
            f"posterior_memory must be between 0 and memory ({memory}) episodes, or None for "
            f"all of them; got {posterior_memory!r}."
        )


@dataclasses.dataclass(frozen=True)
class _Episode:
    events: np.ndarray
    evidence: EpisodeEvidence | None


class EvlModel:
    """The evolving reward of one cooperation, updated once per episode.

    Args:
        grid: The state grid over the board's ball region.
        method: "evl" (posterior and guidance features) or "bayes" (posterior only).
        memory: Number of earlier episodes remembered besides the newest one.
        posterior_memory: Number of those earlier episodes the SMBI posterior learns from
            (the newest ones); None: all ``memory`` (the full-memory ablation). The default
            0 is the paper's pure Bayesian method, "highly depended on the online sample":
            the posterior of the latest episode alone, while the features ("evl") keep the
            history. docs/model.md quotes the paper for each reading.
        smbi: The goal model; default ``Smbi(grid)``.
        features: The guidance features; default ``GuidanceFeatures(grid)``.
        weights: The weights of Eq. 10; default the paper's Table I.
    """

    def __init__(
        self,
        grid: StateGrid,
        method: str = "evl",
        memory: int = 50,
        posterior_memory: int | None = 0,
        smbi: Smbi | None = None,
        features: GuidanceFeatures | None = None,
        weights: RewardWeights | None = None,
    ) -> None:
        self.method = check_method(method, learning=True)
        if int(memory) < 0:
            raise InvalidParameterError(f"memory must be >= 0 episodes; got {memory!r}.")
        check_posterior_memory(posterior_memory, memory)
        self.grid = grid
        self.memory = int(memory)
        self.posterior_memory = self.memory if posterior_memory is None else int(posterior_memory)
        self.smbi = Smbi(grid) if smbi is None else smbi
        self.features = GuidanceFeatures(grid) if features is None else features
        self.weights = RewardWeights() if weights is None else weights
        for name, part in (("smbi", self.smbi), ("features", self.features)):
            if part.grid != grid:
                raise InvalidParameterError(
                    f"The {name} model is on grid {part.grid}, not the EVL model's grid {grid}."
                )
        self._history: collections.deque[_Episode] = collections.deque(maxlen=self.memory + 1)
        self._episodes = 0
        self.posterior: GoalPosterior = self.smbi.prior()
        self.reward: RewardMap = self._reward_map()

    @property
    def remembered(self) -> int:
        """Number of episodes in memory, the newest included."""
        return len(self._history)

    def update(self, trajectory: np.ndarray, dt: float) -> RewardMap:
        """Learns from one finished episode and returns the new reward.

        Args:
            trajectory: The episode's ball positions, shape (N, 2) [m] in the board frame.
            dt: Sample time of the trajectory [s].

        Returns:
            The new reward map (also kept as :attr:`reward`).
        """
        states = as_states(trajectory)
        evidence = self.features.evidence(states, dt) if self.method == "evl" else None
        self._history.append(_Episode(self.smbi.events(states, dt), evidence))
        self._episodes += 1
        counts = np.zeros(self.grid.shape)
        for episode in list(self._history)[-(self.posterior_memory + 1):]:
            counts += episode.events
        self.posterior = self.smbi.fit(counts, warm_start=self.posterior)
        self.reward = self._reward_map()
        return self.reward

    def _reward_map(self) -> RewardMap:
        features: dict[str, np.ndarray] = {}
        if self.method == "evl":
            features = self.features.distributions(
                [e.evidence for e in self._history if e.evidence is not None]
            )
        posterior = self.posterior.distribution
        return RewardMap(
            grid=self.grid,
            values=evolving_reward(posterior, features, self.weights, self.method),
            method=self.method,
            prior=self.posterior.prior_distribution,
            posterior=posterior,
            features=features,
            episodes=self._episodes,
        )
