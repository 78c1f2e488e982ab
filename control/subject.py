"""A simulated subject: a person with a general goal who specifies it while cooperating.

No human subjects are at hand, so this stands in for the paper's 15 (section IV-A). A
subject

* knows only a general goal at first (:class:`control.goal.GoalRegion`) and feels a
  private comfort (:class:`control.goal.Comfort`) where the ball actually is;
* specifies the goal over time (:class:`control.belief.GoalBelief`): it steers toward
  targets drawn from its belief, so it roams its region while the goal is general; the
  belief narrows with experience, keeps its memory across the episodes of a session, and
  is pulled toward acceptable places where the partner keeps the ball;
* acts like a person holding a board (:class:`SimulatedHuman`): reaction delay, limited
  gain, motor noise, saturation, fast strong corrections near walls and open edges, and
  yielding when the partner persistently disagrees;
* stops the cooperation when the ball has stayed near an acceptable place for a few
  seconds and it is sure of its goal;
* hovers between the general goal's two or three candidate places: some episodes start by
  trying a place its belief does not point at, and a scare at a wall or an open edge can
  send it to a safe but unpreferred place for a while (:attr:`SimulatedHuman.detour`), so
  an episode's trajectory can mislead about where it will settle, and a place tried early,
  left and chosen again later is a recall;
* yields for a while only: holding the ball where it does not want it keeps costing it
  effort, and it pushes for its own goal again once the strain has eased or after
  ``yield_hold`` at the latest (:attr:`SimulatedHuman.reasserts` counts both).

One object is one session: :meth:`SimulatedHuman.reset` starts a new episode and keeps
the belief; a new object is a new session. A subject is deterministic given (seed,
index): its traits (:class:`control.traits.Traits`) and each episode's noise come from
its own generator, never from the task's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from control.belief import BeliefParameters, GoalBelief
from control.board import CONTROL_TIMESTEP, MAX_TILT, RATE_LIMIT, BoardInfo
from control.errors import ParameterError
from control.goal import BoardSides, Comfort, GoalRegion, candidate_places
from control.human import Human, Observation
from control.motor import DelayLine, MotorNoise
from control.traits import Traits

G_BALL = 5.0 / 7.0 * 9.81  # [m/s^2] a rolling ball's acceleration per unit sin(tilt)
BRAKE_TILT = np.deg2rad(12.0)  # [rad] largest tilt of a fast correction
BRAKE_SAFETY = 2.0  # a correction brakes this many times harder than just enough
BRAKE_ROOM = 0.01  # [m] room assumed left when the ball is already at the side
YIELD_RELAX = 1.0  # [s] time constant with which a yielding subject stops pushing
RELEASE_SHARE = 0.5  # a yield ends once the strain is below this share of its onset
EFFORT_WEIGHT = 0.1  # goodness lost per unit of own effort (|a_h| / sqrt 2)
DISAGREEMENT_WEIGHT = 0.1  # goodness lost at DISAGREEMENT_STRAIN of hand-board mismatch
DISAGREEMENT_STRAIN = np.deg2rad(15.0)  # [rad]
ACCEPT_COMFORT = 0.6  # comfort from which a place is acceptable to stop at
STOP_AFTER = 8.0  # [s] no subject stops before this much of an episode
# The subject stops only once its belief has narrowed to this share of its spread at the
# session's start (3 cm of the walled region's 11 cm): how sure is sure goes with how
# general the goal was, so a small region does not end its sessions sooner.
STOP_SPREAD_SHARE = 0.27
STOP_CHECK = 5  # [steps] how often the subject asks itself whether to stop
SETTLED_RADIUS = 0.04  # [m] the ball is at a target when this near it
ALARM_SPEED = 0.01  # [m/s] slower than this the ball is not heading anywhere
NOISE_TAU = 0.3  # [s] correlation time of the motor noise
SCARE_AFTER = 1.0  # [s] the episode's first moments (the ball set down) scare nobody
AIMED_RADIUS = 0.05  # [m] a candidate place this near the belief's mean is the one aimed at


@dataclasses.dataclass(frozen=True)
class _Percept:
    p: np.ndarray  # ball position (x, y) [m], board frame
    v: np.ndarray  # ball velocity [m/s]
    angles: np.ndarray  # measured (roll, pitch) [rad]
    hand: np.ndarray  # the subject's own hand (roll, pitch) [rad] at that moment


class SimulatedHuman(Human):
    """A simulated subject on one board; one object is one session.

    Each step it perceives the observation of :attr:`delay_steps` steps ago (walls and
    edges at half that delay), predicts the ball's present state with a forward model,
    wants a ball acceleration from a PD law toward its current :attr:`target`, turns that
    into a board tilt and drives its hand toward it (its hand is felt without delay).
    Where the board lags the hand, as when a partner resists, it learns to push harder;
    where the mismatch stays above its tolerance it yields and lets its hand go with the
    board. Its command is the hand's rate, saturated at its effort limit (full effort in a
    fast correction).

    The trait ranges (:data:`control.traits.TRAIT_RANGES`, each trait's meaning in
    :class:`control.traits.Traits`) and this module's constants were fixed from the
    subject's own behaviour with a level-holding, a helpful and a start-holding partner,
    never against a learning method (``python scripts/calibrate_subject.py``); the record
    is docs/subject.md.

    Args:
        info: The board the subject holds (``control.board.BoardInfo``).
        traits: Who the subject is.
        entropy: Seeds the subject's own generators, one per episode.
        control_timestep: Time between two calls of :meth:`act` [s].
        rate_limit: Tilt rate of the hand at |command| = 1 [rad/s] (the task's).
        hand_limit: Largest tilt of the hand [rad] (the task's).
    """

    def __init__(
        self,
        info: BoardInfo,
        traits: Traits,
        entropy: tuple[int, ...] = (0,),
        control_timestep: float = CONTROL_TIMESTEP,
        rate_limit: float = RATE_LIMIT,
        hand_limit: float = MAX_TILT,
    ) -> None:
        if not control_timestep > 0:
            raise ParameterError(f"control_timestep must be > 0 [s], got {control_timestep}.")
        self.info = info
        self.traits = traits
        self.entropy = tuple(int(e) for e in entropy)
        self.dt = float(control_timestep)
        self.rate_limit = float(rate_limit)
        self.hand_limit = float(hand_limit)
        self.sides = BoardSides.from_info(info)
        self.region = GoalRegion.for_board(info)
        fraction = np.array([traits.preference_x, traits.preference_y])
        favourite = self.region.lower + fraction * (self.region.upper - self.region.lower)
        # The rivals come from the subject's own seed, a child apart from the episodes'.
        places = candidate_places(
            self.region, favourite, int(traits.candidate_count),
            np.random.default_rng(np.random.SeedSequence(self.entropy, spawn_key=(2**31,))),
        )
        self.comfort = Comfort(
            region=self.region,
            sides=self.sides,
            places=places,
            appeal=np.r_[1.0, np.full(len(places) - 1, traits.rival_appeal)],
            preference_width=traits.preference_width,
            wall_margin=traits.wall_margin,
            edge_margin=traits.edge_margin,
        )
        self.belief = GoalBelief(
            self.region,
            info.ball_extent,
            BeliefParameters(
                accept_value=ACCEPT_COMFORT,
                familiarity_weight=traits.familiarity_weight,
                temperature_half=traits.temperature_half,
            ),
        )
        self._stop_spread = STOP_SPREAD_SHARE * self.belief.spread()  # [m]
        self.delay_steps = max(1, round(traits.reaction_delay / self.dt))
        self.reflex_steps = max(1, self.delay_steps // 2)
        self._kp = traits.natural_frequency**2
        self._kd = 2.0 * traits.damping_ratio * traits.natural_frequency
        self._percepts: DelayLine[_Percept] = DelayLine(self.delay_steps)
        self._noise = MotorNoise(traits.noise_std, NOISE_TAU, self.dt)
        # The ball's last stop_dwell seconds, a ring buffer.
        self._recent = np.zeros((max(1, round(traits.stop_dwell / self.dt)), 2))
        self._resets = 0
        self.yields = 0
        self.reasserts = 0
        # (episode, "trial" or "retreat", place) of every detour of the session.
        self.detours: list[tuple[int, str, np.ndarray]] = []
        self.action = np.zeros(2)
        self.yielding = False
        self.correcting = np.zeros(2, dtype=bool)
        self._start_episode()

    # -- the Human interface ------------------------------------------------------------

    def reset(self, random: np.random.Generator) -> None:
        """Starts the next episode of the session; the belief (memory) is kept.

        ``random`` (the task's generator) is not used: the subject's noise comes from its
        own seed, so the subject is the same whatever else draws from the task's.
        """
        self._resets += 1
        self._start_episode()

    @property
    def wants_to_stop(self) -> bool:
        return self._stop

    @property
    def intended_goal(self) -> np.ndarray:
        """The subject's goal as specific as it has become: the centre of its belief,
        (x, y) [m] in the board frame; :attr:`goal_spread` says how specific."""
        return self.belief.mean()

    @property
    def goal_spread(self) -> float:
        """How general the subject's goal still is: the belief's RMS spread [m]."""
        return self.belief.spread()

    @property
    def hand(self) -> np.ndarray:
        """The subject's hand (roll, pitch) [rad] as it feels it: the task's human target."""
        return self._hand.copy()

    @property
    def places(self) -> np.ndarray:
        """The general goal's candidate places (K, 2) [m], the favourite first."""
        return np.asarray(self.comfort.places).copy()

    @property
    def detour(self) -> str | None:
        """"trial" or "retreat" while the subject keeps the ball at a place its belief does
        not point at, else None."""
        return self._detour

    @property
    def target(self) -> np.ndarray:
        """The place the subject is steering the ball to now, (x, y) [m]: a draw from its
        belief, so it roams the region while the goal is general."""
        return self._target.copy()

    def act(self, observation: Observation) -> np.ndarray:
        self._percepts.push(
            _Percept(
                p=np.array(observation["ball_position"], dtype=float),
                v=np.array(observation["ball_velocity"], dtype=float),
                angles=np.array(observation["board_angles"], dtype=float),
                hand=self._hand.copy(),
            )
        )
        seen = self._percepts.read(self.delay_steps)
        quick = self._percepts.read(self.reflex_steps)
        self._time += self.dt
        # What the subject feels of a disagreement: the board is not where its hand is.
        strain = math.dist(seen.hand, seen.angles)

        self._feel(seen.p, strain)
        self._update_yield(strain)
        self._update_stop(seen.p)
        self._update_target(seen.p)

        was_correcting = bool(self.correcting.any())
        tilt, fast = self._wanted_tilt(seen, quick)
        if self.correcting.any() and not was_correcting:
            self._scared()
        t = self.traits
        if self.yielding:
            # Easing off: stop insisting and let the hand go with the board.
            self._push *= 1.0 - self.dt / YIELD_RELAX
            hand_target = t.yield_share * tilt + (1.0 - t.yield_share) * seen.angles
        else:
            # Where the board lags the hand (a partner resisting), the hand leads it by as
            # much: the subject feels the lag and pushes the harder for it.
            self._push += self.dt / t.push_time * ((seen.hand - seen.angles) - self._push)
            hand_target = tilt + self._push
        gain = np.where(fast, t.hand_gain * t.correction_gain, t.hand_gain)
        limit = np.where(fast, 1.0, t.effort_limit)
        command = np.clip(
            gain * (hand_target - self._hand) + self._noise.step(self._random), -limit, limit
        )
        self._hand = np.clip(
            self._hand + self.rate_limit * self.dt * command, -self.hand_limit, self.hand_limit
        )
        self.action = command
        return command.copy()

    # -- the parts ----------------------------------------------------------------------

    def _start_episode(self) -> None:
        # Each episode's noise is a child of the subject's seed (the traits use the root).
        self._random = np.random.default_rng(
            np.random.SeedSequence(self.entropy, spawn_key=(self._resets,))
        )
        self._noise.reset(self._random)
        self._percepts.clear()
        self._recent_count = 0
        self._time = 0.0
        self._hand = np.zeros(2)
        self._push = np.zeros(2)
        self._pushed_for = 0.0
        self.yielding = False
        self._yielded_for = 0.0
        self._stop = False
        self.action = np.zeros(2)
        self.correcting = np.zeros(2, dtype=bool)
        self._detour: str | None = None
        self._detour_until = 0.0
        self._target = self._draw_target()
        if self._random.uniform() < self.traits.trial_share:
            self._start_detour("trial", self.traits.trial_time)
        self._targeted_for = 0.0
        self._settled_for = 0.0

    def _unaimed_places(self) -> np.ndarray:
        """The candidate places the belief does not point at now, (J, 2) [m]."""
        places = np.asarray(self.comfort.places)
        return places[np.linalg.norm(places - self.belief.mean(), axis=-1) > AIMED_RADIUS]

    def _start_detour(self, reason: str, duration: float, place: np.ndarray | None = None) -> None:
        if place is None:
            others = self._unaimed_places()
            if len(others) == 0:
                return
            place = others[self._random.integers(len(others))]
        self._detour = reason
        self._detour_until = self._time + duration
        self._target = np.asarray(place, dtype=float).copy()
        self.detours.append((self._resets, reason, self._target.copy()))

    def _scared(self) -> None:
        """A fast correction began: perhaps retreat to the refuge, the safest candidate
        place the belief does not point at; at most one detour per episode."""
        if self._time < SCARE_AFTER or any(e == self._resets for e, _, _ in self.detours):
            return
        if self._random.uniform() >= self.traits.retreat_share:
            return
        others = self._unaimed_places()
        if len(others):
            refuge = others[int(np.argmax(self.comfort.safety(others)))]
            self._start_detour("retreat", self.traits.retreat_time, refuge)

    def _draw_target(self) -> np.ndarray:
        return np.clip(self.belief.sample(self._random), self.sides.lower, self.sides.upper)

    def _update_target(self, p: np.ndarray) -> None:
        """Tries the next target once the ball has settled at this one for a while, or
        when this one has taken too long: a general goal makes the subject roam its region,
        a specific one keeps it in place (every draw then lands near the same spot)."""
        t = self.traits
        if self._detour is not None:
            if self._time < self._detour_until:
                return
            self._detour = None
            self._target = self._draw_target()
            self._targeted_for = 0.0
            self._settled_for = 0.0
        self._targeted_for += self.dt
        near = math.dist(p, self._target) <= SETTLED_RADIUS
        self._settled_for = self._settled_for + self.dt if near else 0.0
        if self._settled_for >= t.try_time or self._targeted_for >= t.reaim_period:
            self._target = self._draw_target()
            self._targeted_for = 0.0
            self._settled_for = 0.0

    def _feel(self, p: np.ndarray, strain: float) -> None:
        """Folds how good the ball's place feels now into the belief."""
        effort = math.hypot(*self.action) / math.sqrt(2.0)
        disagreement = min(1.0, strain / DISAGREEMENT_STRAIN)
        goodness = float(self.comfort(p)) - EFFORT_WEIGHT * effort - DISAGREEMENT_WEIGHT * disagreement
        self.belief.observe(p, goodness, self.dt)

    def _update_yield(self, strain: float) -> None:
        t = self.traits
        self._pushed_for = self._pushed_for + self.dt if strain > t.yield_strain else 0.0
        if not self.yielding and self._pushed_for >= t.patience:
            self.yielding = True
            self.yields += 1
            self._yielded_for = 0.0
        elif self.yielding and strain < RELEASE_SHARE * t.yield_strain:
            # The strain eased (the hand went with the board): it pushes for its own goal
            # again, so this end of a yield is a re-assert as well.
            self.yielding = False
            self.reasserts += 1
        elif self.yielding:
            self._yielded_for += self.dt
            if self._yielded_for >= t.yield_hold:
                # Not giving in for good: it pushes for its own goal again.
                self.yielding = False
                self.reasserts += 1
                self._pushed_for = 0.0

    def _update_stop(self, p: np.ndarray) -> None:
        n = len(self._recent)
        self._recent[self._recent_count % n] = p
        self._recent_count += 1
        # A person judges this now and then, not at every step.
        # Nobody stops while trying a place or recovering from a scare.
        if self._stop or self._detour is not None or self._time < STOP_AFTER or self._recent_count < n:
            return
        if self._recent_count % STOP_CHECK:
            return
        points = self._recent
        centre = points.mean(axis=0)
        self._stop = bool(
            np.max(np.linalg.norm(points - centre, axis=-1)) <= self.traits.stop_radius
            and self.comfort(centre) >= ACCEPT_COMFORT
            and self.belief.spread() <= self._stop_spread
        )

    def _wanted_tilt(self, seen: _Percept, quick: _Percept) -> tuple[np.ndarray, np.ndarray]:
        """The board tilt (roll, pitch) [rad] the subject wants now, and on which of the two
        it is making a fast correction."""
        t = self.traits
        # A forward model bridges the reaction delay: where the ball is by now.
        lag = self.delay_steps * self.dt
        a_seen = G_BALL * np.array([np.sin(seen.angles[1]), -np.sin(seen.angles[0])])
        p_now = seen.p + seen.v * lag + 0.5 * a_seen * lag**2
        v_now = seen.v + a_seen * lag
        a_max = G_BALL * np.sin(t.max_tilt)
        accel = np.clip(self._kp * (self._target - p_now) - self._kd * v_now, -a_max, a_max)
        self.correcting, ahead = self._alarms(quick)
        # A correction stops the ball in half the room left, as hard as that takes.
        needed = BRAKE_SAFETY * quick.v**2 / (2.0 * np.maximum(ahead, BRAKE_ROOM))
        brake = -np.sign(quick.v) * np.minimum(needed, G_BALL * np.sin(BRAKE_TILT))
        accel = np.where(self.correcting, brake, accel)
        # Ball axis x is steered by pitch, y by roll (+roll sends the ball toward -y).
        tilt = np.array([-np.arcsin(accel[1] / G_BALL), np.arcsin(accel[0] / G_BALL)])
        return tilt, self.correcting[::-1]

    def _alarms(self, quick: _Percept) -> tuple[np.ndarray, np.ndarray]:
        """Per ball axis (x, y): is the ball about to hit a wall or leave over an edge,
        and how much room [m] is left ahead of it."""
        v = quick.v
        ahead = np.maximum(np.where(v > 0, self.sides.upper - quick.p, quick.p - self.sides.lower), 0.0)
        is_open = np.where(v > 0, self.sides.open_upper, self.sides.open_lower)
        horizon = self.traits.alarm_horizon * np.where(is_open, 2.0, 1.0)
        speed = np.abs(v)
        return (speed > ALARM_SPEED) & (ahead < horizon * speed), ahead
