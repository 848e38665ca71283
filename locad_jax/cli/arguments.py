"""The command line's inputs, checked before anything runs (one ``ValueError`` line each)."""

import datetime
import json
import os

import numpy as np

DEFAULT_PARTICIPANTS = 8


def parse_sets(items) -> dict:
    """``["NAME=VALUE", ...]`` to ``{name: value}`` by the parameter tree's names.

    A parameter with a shape takes comma-separated numbers in row-major order
    (``gains=0.28,-0.029,...``, 8 of them). Ranges are checked later, with the
    experiment's settings. ValueError names the bad item.
    """
    from ..model.params import specs   # JAX: only for commands that take --set

    known = specs()
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        name, value = (x.strip() for x in item.split("=", 1))
        if name not in known:
            raise ValueError(f"--set {name}: unknown parameter (`locad params` lists them); "
                             f"known: {', '.join(known)}")
        shape = known[name].spec.shape
        try:
            numbers = [float(v) for v in value.split(",")]
        except ValueError:
            raise ValueError(f"--set {name}: value {value!r} is not a number"
                             + (" list" if shape else "")) from None
        size = int(np.prod(shape)) if shape else 1
        if len(numbers) != size:
            raise ValueError(f"--set {name}: expected {size} comma-separated numbers for shape "
                             f"{shape}, got {len(numbers)}")
        out[name] = np.reshape(numbers, shape).tolist() if shape else numbers[0]
    return out


def check_out(out: str) -> None:
    """ValueError unless ``out`` is, or can be made, a writable folder (checked before
    any simulation; nothing is created)."""
    path = os.path.abspath(out)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {out}: is an existing file, not a folder")
    parent = path
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ValueError(f"--out {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: {parent} is not writable")


def positive(**flags) -> None:
    """ValueError naming the first flag (``--participants``) whose given value is below 1."""
    for name, value in flags.items():
        if value is not None and value < 1:
            raise ValueError(f"--{name.replace('_', '-')}={value}: must be >= 1")


def default_out(name: str) -> str:
    """``runs/NAME-<timestamp>``."""
    return os.path.join("runs", f"{name}-" + datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))


def population_args(args, exp) -> tuple:
    """``(participants, seed, strides)`` of ``--participants``, ``--seed``, ``--strides``,
    with the defaults (8, 0, the experiment's strides)."""
    return (DEFAULT_PARTICIPANTS if args.participants is None else args.participants,
            0 if args.seed is None else args.seed,
            exp.n_strides if args.strides is None else args.strides)


def read_run(path) -> dict:
    """The run record of ``locad run`` (run.json) for ``--from``."""
    try:
        with open(path) as f:
            rec = json.load(f)
    except OSError as err:
        raise ValueError(f"--from {path}: cannot read: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"--from {path}: not JSON: {err}") from None
    missing = [k for k in ("experiment_spec", "overrides", "seed", "participants", "strides")
               if k not in rec]
    if missing:
        raise ValueError(f"--from {path}: not a run.json of this version (no {missing[0]!r})")
    return rec


def with_vary(exp, items, overrides=None):
    """``exp`` with the ``--vary NAME=DIST`` distributions, validated against the
    parameters' ranges at the experiment's values (with ``overrides``)."""
    if not items:
        return exp
    from ..workflows.experiments import validate_vary
    from ..workflows.variability import parse_items

    exp = exp.with_vary(parse_items(items))
    validate_vary(exp, **(overrides or {}))
    return exp


def parse_theories(text) -> list:
    """``"a,b"`` to ``["a", "b"]`` (None: every registered theory); ValueError names
    ``--theories`` and the known theories."""
    from ..workflows.theories import THEORIES

    if text is None:
        return list(THEORIES)
    names = [t.strip() for t in text.split(",")]
    known = ", ".join(THEORIES)
    if not all(names):
        raise ValueError(f"--theories {text!r}: an empty name; known: {known}")
    for n in names:
        if n not in THEORIES:
            raise ValueError(f"--theories: unknown theory {n!r}; known: {known}")
    if len(set(names)) != len(names):
        raise ValueError(f"--theories {text!r}: a theory is named twice")
    return names


def check_cluster(args) -> None:
    """``--scheduler`` and ``--workers``: at most one, workers >= 1."""
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("give one of --scheduler ADDRESS or --workers N, not both")
    positive(workers=args.workers)


def cluster_flags(args) -> list:
    """The ``--scheduler``/``--workers`` flags of ``args`` (for a resume command)."""
    return (["--scheduler", args.scheduler] if args.scheduler else []) + \
        (["--workers", str(args.workers)] if args.workers else [])
