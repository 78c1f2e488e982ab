"""What a hardware episode did: the steps' gaps gathered (:class:`EpisodeStats`) and summed
up (:class:`HardwareSummary`), with what the link to the arm saw."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from robots.mico.arm import LinkReport
from twin.run import EpisodeSummary

# Below this share of steps with the ball measured, a run warns: the twin ran blind.
MIN_SEEN_FRACTION = 0.5


@dataclasses.dataclass(frozen=True)
class HardwareSummary:
    """What a hardware run did, with the twin's prediction gap."""

    episode: EpisodeSummary
    ball_gap_median_mm: float
    ball_gap_p95_mm: float
    joint_gap_median_deg: float
    ball_seen_fraction: float
    camera_hz: float
    tracking_error_median_mm: float | None  # only with a stand-in world (ground truth)
    feedback_gap_p99_ms: float | None = None  # an arm behind a link: time between a joint's states, p99
    feedback_gap_max_ms: float | None = None
    saturated_readings: int | None = None  # an arm behind a link: state readings clamped to the wire

    def warning(self) -> str | None:
        """A warning when the camera measured the ball in under :data:`MIN_SEEN_FRACTION` of
        the steps (the twin then ran on its own prediction); None otherwise."""
        if self.ball_seen_fraction >= MIN_SEEN_FRACTION:
            return None
        return (
            f"episode {self.episode.episode}: the ball was measured in {100 * self.ball_seen_fraction:.0f} % "
            f"of steps (under {100 * MIN_SEEN_FRACTION:.0f} %); are the board's markers in the camera's "
            "view, lit, and is the calibration this camera's?"
        )

    def line(self) -> str:
        out = (
            f"{self.episode.line()}; twin-vs-measured gap: ball median {self.ball_gap_median_mm:.1f} mm "
            f"(p95 {self.ball_gap_p95_mm:.1f} mm), joints median {self.joint_gap_median_deg:.2f} deg; "
            f"ball measured in {100 * self.ball_seen_fraction:.0f} % of steps "
            f"(camera {self.camera_hz:.1f} Hz)"
        )
        if self.tracking_error_median_mm is not None:
            out += f"; tracking error median {self.tracking_error_median_mm:.1f} mm"
        if self.feedback_gap_p99_ms is not None:
            out += (
                f"; CAN feedback gap p99 {self.feedback_gap_p99_ms:.1f} ms "
                f"(max {self.feedback_gap_max_ms:.1f} ms), {self.saturated_readings} saturated readings"
            )
        return out


def _nanpercentile(values: Sequence[float], q: float, scale: float = 1.0) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.nanpercentile(a, q) * scale) if np.any(np.isfinite(a)) else float("nan")


@dataclasses.dataclass
class EpisodeStats:
    """The per-step figures of one hardware episode, gathered as it runs.

    Attributes:
        ball_gaps: Twin-predicted minus tracked ball, per step [m] (NaN: not seen).
        joint_gaps: Largest joint gap, per step [rad].
        seen: Whether the ball was tracked, per step.
        tracking_errors: Tracked minus true ball, where a stand-in world knows it [m].
        frames: Camera frames taken.
    """

    ball_gaps: list[float] = dataclasses.field(default_factory=list)
    joint_gaps: list[float] = dataclasses.field(default_factory=list)
    seen: list[bool] = dataclasses.field(default_factory=list)
    tracking_errors: list[float] = dataclasses.field(default_factory=list)
    frames: int = 0

    def summary(self, episode: EpisodeSummary, link: LinkReport | None, ground_truth: bool) -> HardwareSummary:
        """The episode's :class:`HardwareSummary`; ``ground_truth``: a stand-in world
        measured the tracking error."""
        wall = episode.wall_seconds
        errors = self.tracking_errors
        gaps_ms = link.feedback_gaps * 1e3 if link is not None else np.zeros(0)
        return HardwareSummary(
            episode=episode,
            ball_gap_median_mm=_nanpercentile(self.ball_gaps, 50, 1e3),
            ball_gap_p95_mm=_nanpercentile(self.ball_gaps, 95, 1e3),
            joint_gap_median_deg=_nanpercentile(self.joint_gaps, 50, 180.0 / np.pi),
            ball_seen_fraction=float(np.mean(self.seen)) if self.seen else 0.0,
            camera_hz=self.frames / wall if wall > 0 else 0.0,
            tracking_error_median_mm=float(np.median(errors) * 1e3) if ground_truth and errors else None,
            feedback_gap_p99_ms=float(np.percentile(gaps_ms, 99)) if gaps_ms.size else None,
            feedback_gap_max_ms=float(gaps_ms.max()) if gaps_ms.size else None,
            saturated_readings=link.saturated_readings if link is not None else None,
        )
