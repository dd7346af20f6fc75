"""Learning: advantage estimation and observation normalisation for the PPO meta-learner."""
