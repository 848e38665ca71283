"""Checks of the fields of an experiment file (TOML, or a run.json's experiment_spec)."""

import math


def number(path, field: str, value, integer: bool = False, minimum: float | None = None):
    """``value`` checked to be a number (an integer, >= ``minimum``); ValueError names
    the file and the field."""
    kind = "an integer" if integer else "a number"
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (integer and (not math.isfinite(value) or value != int(value)))):
        raise ValueError(f"{path}: {field} = {value!r} is not {kind}")
    if minimum is not None and not value >= minimum:
        raise ValueError(f"{path}: {field} = {value!r} must be >= {minimum}")
    return int(value) if integer else float(value)
