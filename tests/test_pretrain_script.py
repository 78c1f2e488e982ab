"""The pretraining script's options: a partner who sometimes pushes, a bonus for yielding,
a thrown ball."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from control.human import Human, LevelHuman
from learning.agent import pretraining as pretrain
from learning.agent.reward_env import RewardMapEnv
from twin.gym_env import BoardEnv

_SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "pretrain_fixed.py"
_spec = importlib.util.spec_from_file_location("pretrain_fixed", _SCRIPT)
script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(script)



class Pushing(Human):
    def __init__(self, command):
        self.command = np.asarray(command, dtype=float)

    def act(self, observation):
        return self.command


def _rewards(human, action, weight):
    env = RewardMapEnv(BoardEnv("walled", human=human, steps=5), lambda states: np.full(len(states), 0.4))
    env = pretrain.AgreementBonus(env, weight)
    env.reset(seed=0)
    return [env.step(np.asarray(action, dtype=np.float32))[1] for _ in range(3)]


@pytest.mark.parametrize(
    "action, agree", [((0.5, 0.0), 1.0), ((-0.5, 0.0), 0.0), ((0.0, 0.5), 0.5)]
)
def test_the_agreement_bonus_rewards_going_along_with_the_partners_push(action, agree):
    rewards = _rewards(Pushing((0.6, 0.0)), action, weight=0.3)
    assert rewards == pytest.approx([0.7 * 0.4 + 0.3 * agree] * 3, abs=1e-6)


def test_an_idle_partner_leaves_nothing_to_disagree_with():
    assert _rewards(Pushing((0.0, 0.0)), (-0.5, 0.0), weight=0.3) == pytest.approx([0.58] * 3)


def test_the_sometimes_pushing_partner_pushes_in_about_its_share_of_episodes():
    partner = pretrain.SometimesPushing(share=0.25, push=0.6)
    random = np.random.default_rng(0)
    pushing = 0
    for _ in range(400):
        partner.reset(random)
        pushing += partner.active is partner.pushing
    assert 70 <= pushing <= 130 and isinstance(partner.level, LevelHuman)


def test_a_thrown_start_rolls_away_at_no_more_than_the_speed_asked():
    env = pretrain.ScatteredStart(BoardEnv("open", human=LevelHuman(), steps=10), share=1.0, speed=0.4)
    speeds = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        start = obs[:2].copy()
        for _ in range(4):
            obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        speed = float(np.linalg.norm(obs[2:4]))
        # It rolls (no slip, so it keeps its speed) and really moves across the board.
        assert np.linalg.norm(obs[:2] - start) == pytest.approx(0.2 * speed, rel=0.25, abs=2e-3)
        speeds.append(speed)
    assert max(speeds) <= 0.4 + 0.02 and max(speeds) > 0.1


def test_a_scattered_start_without_a_throw_is_at_rest():
    env = pretrain.ScatteredStart(BoardEnv("open", human=LevelHuman(), steps=10), share=1.0)
    obs, _ = env.reset(seed=3)
    assert np.linalg.norm(obs[2:4]) < 1e-3


@pytest.mark.parametrize(
    "argv, message",
    [(["--width", "nan"], "finite number > 0"), (["--agreement", "1.5"], "share in [0, 1]"),
     (["--push-share", "-0.1"], "share in [0, 1]"), (["--throw", "-1"], "finite number >= 0")],
)
def test_bad_pretraining_options_exit_2_with_what_is_valid(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        script.main(["--board", "open", *argv])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
