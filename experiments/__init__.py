"""Experiment configs (TOML) and the runner that turns them into tidy results."""
