"""Orchestration above sim, perception and control: episodes, recording, evaluation, the demo CLI."""
