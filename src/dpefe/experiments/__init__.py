"""Experiments: configurations, the runner, the results store."""
