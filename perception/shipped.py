"""Where the shipped AffordanceNet weights live (torch-free, so command-line front ends can name the default
without loading the network)."""

from pathlib import Path

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "affordancenet_lite.pt"
