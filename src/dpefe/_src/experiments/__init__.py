"""Experiments: agent presets, run configurations, the runner, the results store and summaries."""
