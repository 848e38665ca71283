"""Devices acting on the walker, registered by name.

Adding a device: a module defining its parameter group (a NamedTuple with
:class:`~locad_jax.spec.Spec` annotations) and a :class:`Device`, one line
in :data:`REGISTRY`, and one field in :class:`locad_jax.params.Params`.
"""

from . import delayed, exoskeleton, frequency, periodic
from .base import Device
from .delayed import DelayedExoskeleton
from .exoskeleton import NO_EXO, Exoskeleton, Triangle
from .frequency import FrequencyExoskeleton
from .periodic import ImpulseTrain, PeriodicExoskeleton

#: Registered devices, in the order they act (name -> Device).
REGISTRY = {d.name: d for d in (exoskeleton.DEVICE, delayed.DEVICE, periodic.DEVICE, frequency.DEVICE)}

__all__ = ["REGISTRY", "DelayedExoskeleton", "Device", "Exoskeleton", "FrequencyExoskeleton",
           "ImpulseTrain", "NO_EXO", "PeriodicExoskeleton", "Triangle"]
