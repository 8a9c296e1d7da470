"""Perception: RGB -> objects and affordance masks (AffordanceNet), dataset, metrics, geometry."""
