"""sct_core package."""
