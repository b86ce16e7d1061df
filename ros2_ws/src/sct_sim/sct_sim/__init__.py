"""sct_sim package."""
