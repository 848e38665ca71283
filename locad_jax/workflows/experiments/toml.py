"""Experiments from TOML files, in the vocabulary of the built-in ones (docs/EXPERIMENTS.md)."""

from __future__ import annotations

try:
    import tomllib
except ModuleNotFoundError:   # Python < 3.11
    import tomli as tomllib

from ...model import constants as C
from .. import protocols as pr
from .experiment import Experiment
from .fields import number


def read_toml(path) -> dict:
    """A TOML file as a dict; ValueError naming the file if it is missing or not TOML."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: TOML syntax error: {err}") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read: {err.strerror or err}") from None


#: Treadmill speeds accepted without ``allow_any_speed`` (m/s): slow walking to running.
SPEED_RANGE_MPS = (0.1, 3.0)


def check_speed(path, field: str, v: float, speeds_in: str, leg_length: float) -> None:
    """ValueError naming the file and the field unless ``v`` (a treadmill speed, m/s or
    non-dimensional) lies within :data:`SPEED_RANGE_MPS`."""
    lo, hi = SPEED_RANGE_MPS
    su = 1.0 if speeds_in == "m/s" else C.speed_unit(leg_length)
    if lo <= v * su <= hi:
        return
    unit = "" if speeds_in == "m/s" else (f" (non-dimensional, {lo / su:.3g} to {hi / su:.3g} "
                                          f"at leg_length {leg_length:g} m)")
    sign = (" Treadmill speeds are positive (the belt moves backward under the walker; the "
            f"model's sign is applied inside): write {field.split()[-1]} = {-v:g}."
            if v < 0 and lo <= -v * su <= hi else "")
    raise ValueError(f"{path}: {field} = {v:g}: belt speeds must be {lo:g} to {hi:g} m/s"
                     f"{unit}; set allow_any_speed = true to go outside this range.{sign}")


def load_toml(path) -> Experiment:
    """A user experiment from TOML, in the vocabulary of the built-in ones::

        name = "my-split"
        description = "one-minute split"
        strides = 600
        ramp_s = 10
        speeds_in = "m/s"            # or "nondim" (default)
        allow_any_speed = false      # true: speeds outside SPEED_RANGE_MPS allowed
        learning_rate_spread = 0.0
        [vary]                       # per-participant distributions (locad_jax.workflows.variability)
        learning_rate = "lognormal:0.25"
        [config]                     # components by slot and switches (locad_jax.Config fields)
        objective = "energy"
        devices = ["exo"]
        [settings]                   # Params names (`locad params`)
        learning_rate = 2e-4
        exo = { magnitude = 0.2 }    # or "exo.magnitude" = 0.2
        [[phase]]
        seconds = 120                # or minutes = 2
        v1 = 1.1                     # treadmill speed of belt 1 (positive)
        v2 = 1.1                     # default: v1
        label = "baseline"
        [[phase]]
        seconds = 60
        v1 = 1.5
        v2 = 0.75
        label = "adaptation"

    Belt speeds are treadmill speeds, positive (the belt moves backward under the
    walker; the model's negative sign is applied here), within
    :data:`SPEED_RANGE_MPS` unless ``allow_any_speed``. A phase needs a duration
    (``seconds > 0``) or a ramp into it (a gradual change).

    Raises:
      ValueError: one line naming the file and the field.
    """
    from ...model.config import Config, check_selected
    from ...model.params import validate_params

    d = read_toml(path)
    known = {"name", "description", "figure", "strides", "ramp_s", "speeds_in", "leg_length",
             "learning_rate_spread", "settings", "phase", "config", "vary", "imports",
             "allow_any_speed"}
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"{path}: unknown key {sorted(unknown)[0]!r}; known: {sorted(known)}")
    for req in ("name", "strides", "phase"):
        if req not in d:
            raise ValueError(f"{path}: missing {req!r}")
    import_modules(path, d.get("imports", []))
    if not isinstance(d["phase"], list) or not d["phase"]:
        raise ValueError(f"{path}: phase: give one or more [[phase]] tables")
    if d.get("speeds_in", "nondim") not in ("nondim", "m/s"):
        raise ValueError(f"{path}: speeds_in = {d['speeds_in']!r}: 'nondim' or 'm/s'")
    if not isinstance(d.get("allow_any_speed", False), bool):
        raise ValueError(f"{path}: allow_any_speed = {d['allow_any_speed']!r}: true or false")
    leg = number(path, "leg_length", d.get("leg_length", 0.95), minimum=1e-9)
    default_ramp = number(path, "ramp_s", d.get("ramp_s", 10.0), minimum=0)
    speeds_in = d.get("speeds_in", "nondim")
    phases = []
    for j, ph in enumerate(d["phase"]):
        where = f"phase {j + 1}"
        if not isinstance(ph, dict):
            raise ValueError(f"{path}: {where}: give a [[phase]] table")
        bad = set(ph) - {"seconds", "minutes", "v1", "v2", "label", "ramp_s"}
        if bad:
            raise ValueError(f"{path}: {where}: unknown key {sorted(bad)[0]!r}")
        for req in ("v1", "seconds" if "minutes" not in ph else "minutes"):
            if req not in ph:
                raise ValueError(f"{path}: {where}: missing {req!r}")
        secs = (number(path, f"{where} seconds", ph["seconds"], minimum=0) if "seconds" in ph
                else 60.0 * number(path, f"{where} minutes", ph["minutes"], minimum=0))
        speeds = []
        for field in ("v1", "v2"):
            v = number(path, f"{where} {field}", ph.get(field, ph["v1"]))
            if not d.get("allow_any_speed", False):
                check_speed(path, f"{where} {field}", v, speeds_in, leg)
            speeds.append(-v)   # the model's sign: belts move backward
        ramp = None if "ramp_s" not in ph else number(path, f"{where} ramp_s", ph["ramp_s"],
                                                      minimum=0)
        ramp_in = 0.0 if j == 0 else (default_ramp if ramp is None else ramp)
        if secs == 0 and ramp_in == 0:
            raise ValueError(f"{path}: {where}: seconds = 0 with no ramp into it"
                             + (" (the first phase has none)" if j == 0 else "")
                             + ": a phase needs seconds > 0, or ramp_s > 0 for a gradual change")
        phases.append(pr.Phase(secs, *speeds, str(ph.get("label", "")), ramp))
    protocol = pr.Protocol(phases, ramp_s=default_ramp, leg_length=leg, speeds_in=speeds_in)
    settings = {}
    for k, v in d.get("settings", {}).items():
        for name, value in (v.items() if isinstance(v, dict) else [(None, v)]):
            key = k if name is None else f"{k}.{name}"
            settings[key] = number(path, f"[settings] {key}", value)
    if not isinstance(d.get("config", {}), dict):
        raise ValueError(f"{path}: config: give a [config] table of Config fields")
    config = {k: tuple(v) if isinstance(v, list) else v for k, v in d.get("config", {}).items()}
    try:
        Config(**config)
    except TypeError as err:
        raise ValueError(f"{path}: [config] {err}") from None
    except ValueError as err:
        raise ValueError(f"{path}: [config] {err}") from None
    exp = Experiment(str(d["name"]), "", str(d.get("figure", "user")),
                     str(d.get("description", "")), protocol,
                     number(path, "strides", d["strides"], integer=True, minimum=1), settings,
                     number(path, "learning_rate_spread", d.get("learning_rate_spread", 0.0),
                            minimum=0), config, imports=tuple(d.get("imports", ())))
    if not isinstance(d.get("vary", {}), dict):
        raise ValueError(f"{path}: vary: give a [vary] table of NAME = \"DIST\"")
    try:
        protocol.knots()
        validate_params(exp.params())
        check_selected(Config(**config), exp.params())
    except ValueError as err:
        raise ValueError(f"{path}: [settings] {err}" if "parameter" in str(err)
                         else f"{path}: {err}") from None
    try:
        exp = exp.with_vary(d.get("vary", {}))
        validate_vary(exp)
    except ValueError as err:
        raise ValueError(f"{path}: [vary] {err}") from None
    return exp


def import_modules(path, modules) -> None:
    """Import the modules an experiment file names in ``imports`` (its own components,
    registered when imported), with the file's folder on the module search path."""
    import importlib
    import os
    import sys

    if not isinstance(modules, list) or not all(isinstance(m, str) for m in modules):
        raise ValueError(f"{path}: imports = {modules!r}: give a list of module names")
    folder = os.path.dirname(os.path.abspath(path))
    if modules and folder not in sys.path:
        sys.path.insert(0, folder)
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception as err:
            raise ValueError(f"{path}: imports: cannot import {name!r}: "
                             f"{type(err).__name__}: {err}") from None


def validate_vary(exp: Experiment, **overrides) -> None:
    """Check the experiment's distributions against the ranges at its nominal values."""
    from ...model.params import flat_params
    from .. import variability as va

    nominal = flat_params(exp.params(**overrides))
    for name, d in exp.varied.items():
        if isinstance(d, va.Dist):
            va.validate(name, d, nominal[name])
