"""The robot's learner: PPO, the goal frame, the reward as a gym env, rehearsal against
a fitted partner model, and the pretraining of Fixed's holder."""
