"""Named experiments: the release's 45 run types and the paper's experiments beyond, as data.

:mod:`.experiment` (the :class:`Experiment` type), :mod:`.catalogue` (the
built-in ones), :mod:`.toml` (a user's own, from a TOML file), :mod:`.docs`
(docs/EXPERIMENTS.md). :func:`get` finds a built-in one by name or by the
release's run-type name, :func:`find` also a TOML file.
"""

import os

from .catalogue import BUILTIN, EXO_HIGH_NOISE, EXPLICIT_GAIN, FOOT_MASS_ADDED, foot_mass_settings
from .experiment import EXPLICIT_LABEL, Experiment, paper_figure, protocol_settings
from .fields import number
from .toml import load_toml, read_toml, validate_vary

REGISTRY = {e.name: e for e in BUILTIN}
ALIASES = {e.alias: e.name for e in BUILTIN if e.alias}   # the release's run types


def get(name: str) -> Experiment:
    """Experiment by name or release alias (ValueError lists the known ones)."""
    key = ALIASES.get(name, name)
    if key not in REGISTRY:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(REGISTRY)} "
                         "(or a release run-type name, see `locad experiments`)")
    return REGISTRY[key]


def find(name: str, base: str = ".") -> Experiment:
    """A built-in experiment by name or alias, or a TOML experiment file (``*.toml``,
    relative to ``base``)."""
    return load_toml(os.path.join(base, name)) if name.endswith(".toml") else get(name)


__all__ = ["ALIASES", "BUILTIN", "EXO_HIGH_NOISE", "EXPLICIT_GAIN", "EXPLICIT_LABEL",
           "Experiment", "FOOT_MASS_ADDED", "REGISTRY", "find", "foot_mass_settings", "get",
           "load_toml", "number", "paper_figure", "protocol_settings", "read_toml", "validate_vary"]
