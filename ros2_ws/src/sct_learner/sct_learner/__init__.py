"""sct_learner package."""
