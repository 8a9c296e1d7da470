"""Orchestration above sim, perception and control: seeded pick-and-pour episodes and their evaluation."""
