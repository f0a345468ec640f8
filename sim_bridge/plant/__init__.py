"""Simulated pendulum-driven spherical robot: planar rigid body, compliant contact, test course.

Independent of ``onboard`` (import-linter contract): its own derivation of the physics.
"""

from .course import Course, Feature, Surface
from .params import ContactMaterial, PlantParams
from .plant import Plant, PlantState

__all__ = [
    "ContactMaterial",
    "Course",
    "Feature",
    "Plant",
    "PlantParams",
    "PlantState",
    "Surface",
]
