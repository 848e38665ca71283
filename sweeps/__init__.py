"""The shipped sweep specs (TOML package data), named like experiments.

``locad sweep learning-rate`` runs ``learning_rate.toml`` from here; any
other argument is read as a path to a spec file.
"""

import importlib.resources
import os


def names() -> list:
    """Names of the shipped sweeps (``learning-rate``, ...)."""
    files = importlib.resources.files(__name__).iterdir()
    return sorted(f.name[:-5].replace("_", "-") for f in files if f.name.endswith(".toml"))


def path(name: str) -> str:
    """Path of a shipped sweep spec by name, or ``name`` itself if it is a file.

    Raises:
      ValueError: neither a file nor a shipped sweep (lists the shipped ones).
    """
    if os.path.isfile(name) or name.endswith(".toml"):
        return name
    f = importlib.resources.files(__name__) / (name.replace("-", "_") + ".toml")
    if not f.is_file():
        raise ValueError(f"unknown sweep {name!r}: not a file, and the shipped sweeps are "
                         f"{', '.join(names())}")
    return str(f)
