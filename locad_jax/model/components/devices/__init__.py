"""Devices acting on the walker (slot ``device``): a stance force each step.

A device is a :class:`~locad_jax.model.component.Component` in slot
``device``: its ``stance`` hook gives the step's stance force
(:mod:`locad_jax.model.forces`) and its state after the step; an optional
``feedback`` hook adds an input to the controller; ``events`` counts the
events it adds to a half step (its switch-on, impulses).
"""

from . import delayed, exoskeleton, frequency, periodic
from .delayed import DelayedExoskeleton
from .exoskeleton import NO_EXO, Exoskeleton, Triangle
from .frequency import FrequencyExoskeleton
from .periodic import ImpulseTrain, PeriodicExoskeleton

#: The devices of this package, in the order they act when several are selected.
DEVICES = (exoskeleton.COMPONENT, delayed.COMPONENT, periodic.COMPONENT, frequency.COMPONENT)

__all__ = ["DEVICES", "DelayedExoskeleton", "Exoskeleton", "FrequencyExoskeleton",
           "ImpulseTrain", "NO_EXO", "PeriodicExoskeleton", "Triangle"]
