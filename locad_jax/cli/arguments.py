"""The command line's inputs, checked before anything runs (one ``ValueError`` line each)."""

import datetime
import json
import os

import numpy as np

DEFAULT_PARTICIPANTS = 8


def parse_bounds(items) -> dict:
    """``["NAME=LO:HI", ...]`` (``locad fit --bounds``) to ``{name: (lo, hi)}``."""
    out = {}
    for item in items or []:
        name, _, rng = item.partition("=")
        try:
            lo, hi = (float(x) for x in rng.split(":"))
        except ValueError:
            raise ValueError(f"--bounds {item!r}: expected NAME=LO:HI, e.g. "
                             "learning_rate=1e-5:1e-3") from None
        if name.strip() in out:
            raise ValueError(f"--bounds {name.strip()}: given twice")
        out[name.strip()] = (lo, hi)
    return out


def parse_sets(items, flag: str = "--set") -> dict:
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
            raise ValueError(f"{flag} {item!r}: expected NAME=VALUE")
        name, value = (x.strip() for x in item.split("=", 1))
        if name in out:
            raise ValueError(f"{flag} {name}: given twice; give each parameter once")
        if name not in known:
            raise ValueError(f"{flag} {name}: unknown parameter (`locad params` lists them); "
                             f"known: {', '.join(known)}")
        shape = known[name].spec.shape
        try:
            numbers = [float(v) for v in value.split(",")]
        except ValueError:
            raise ValueError(f"{flag} {name}: value {value!r} is not a number"
                             + (" list" if shape else "")) from None
        size = int(np.prod(shape)) if shape else 1
        if len(numbers) != size:
            raise ValueError(f"{flag} {name}: expected {size} comma-separated numbers for "
                             f"shape {shape}, got {len(numbers)}")
        out[name] = np.reshape(numbers, shape).tolist() if shape else numbers[0]
    return out


def check_out(out: str) -> None:
    """ValueError naming ``--out`` unless ``out`` is, or can be made, a writable folder
    (checked before any simulation by writing and removing a temporary file in it, or
    in the nearest folder above it that exists)."""
    import tempfile

    if not out.strip():
        raise ValueError("--out '': give a folder name (or leave --out out for the default)")
    path = os.path.abspath(out)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {out}: is an existing file, not a folder")
    parent = path
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ValueError(f"--out {out}: {parent} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as err:
        raise ValueError(f"--out {out}: cannot write in {parent} "
                         f"({err.strerror or err})") from None


_UNITS = {"K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_size(text: str) -> int:
    """``--max-memory`` text (``8GB``, ``500MB``, ``1.5G``; powers of 1024) to bytes."""
    t = text.strip().upper().removesuffix("IB").removesuffix("B")
    try:
        value, unit = (float(t[:-1]), _UNITS[t[-1]]) if t and t[-1] in _UNITS else (None, None)
    except ValueError:
        value = None
    if value is None or not value > 0:
        raise ValueError(f"--max-memory {text!r}: give a size with a unit, e.g. 8GB or 500MB")
    return int(value * unit)


def _gb(n: int) -> str:
    x = n / 2**30
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def check_memory(max_memory, rows: int, n_strides: int, what: str) -> None:
    """ValueError, with the estimate and the limit, if simulating ``rows`` participants
    x ``n_strides`` strides needs more memory than ``--max-memory`` (default: 90% of
    what the machine has available)."""
    from ..workflows.runner import available_bytes, estimate_bytes

    need = estimate_bytes(rows, n_strides)
    limit = (parse_size(max_memory) if max_memory is not None
             else int(0.9 * available_bytes()))
    if need > limit:
        source = ("--max-memory" if max_memory is not None
                  else "90% of this machine's available memory; --max-memory sets it")
        raise ValueError(f"{what}: needs about {_gb(need)} GB, more than {_gb(limit)} GB "
                         f"({source}); give fewer participants or "
                         "strides, or run it as a sweep (`locad sweep`), which runs in "
                         "chunks that fit")


def positive(**flags) -> None:
    """ValueError naming the first flag (``--participants``) whose given value is below 1."""
    for name, value in flags.items():
        if value is not None and value < 1:
            raise ValueError(f"--{name.replace('_', '-')}={value}: must be >= 1")


#: Seeds ``--seed`` takes: a JAX key's 64-bit integer.
MAX_SEED = 2**63 - 1


def check_seed(seed) -> None:
    """ValueError naming ``--seed`` unless it is None or in ``0 .. MAX_SEED``."""
    if seed is not None and not 0 <= seed <= MAX_SEED:
        raise ValueError(f"--seed={seed}: must be 0 to {MAX_SEED} (2^63 - 1)")


def default_out(name: str) -> str:
    """``runs/NAME-<timestamp>``."""
    return os.path.join("runs", f"{name}-" + datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))


def population_args(args, exp) -> tuple:
    """``(participants, seed, strides)`` of ``--participants``, ``--seed``, ``--strides``,
    with the defaults (8, 0, the experiment's strides)."""
    return (DEFAULT_PARTICIPANTS if args.participants is None else args.participants,
            0 if args.seed is None else args.seed,
            exp.n_strides if args.strides is None else args.strides)


#: The fields of run.json that ``--from`` reruns from; the others record what ran.
RERUN_FIELDS = ("experiment_spec", "overrides", "seed", "participants", "strides")
#: Every field ``locad run`` writes in run.json (:func:`locad_jax.workflows.summary.run_record`).
RUN_FIELDS = RERUN_FIELDS + ("command", "experiment", "alias", "figure", "settings",
                             "learning_rate_spread", "vary", "version", "versions", "wall_s",
                             "falls", "fall_strides", "fall_details", "warnings")


def read_run(path) -> tuple:
    """``(experiment, overrides, participants, seed, strides)`` of a run.json for
    ``--from``, checked as strictly as a TOML experiment: every field known, the
    numbers of the right kind and range, and the recorded ``settings``, ``vary``
    and ``learning_rate_spread`` what :data:`RERUN_FIELDS` give (an edit to them
    would be ignored, so it is an error). ValueError: one line naming the file."""
    from ..workflows.experiments import Experiment, number

    where = f"--from {path}"
    try:
        with open(path) as f:
            rec = json.load(f)
    except OSError as err:
        raise ValueError(f"{where}: cannot read: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{where}: not JSON: {err}") from None
    if not isinstance(rec, dict):
        raise ValueError(f"{where}: not a run.json (a JSON object)")
    missing = [k for k in RERUN_FIELDS if k not in rec]
    if missing:
        raise ValueError(f"{where}: not a run.json of this version (no {missing[0]!r})")
    unknown = sorted(set(rec) - set(RUN_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r}; --from reruns from "
                         f"{', '.join(RERUN_FIELDS)}")
    participants = number(where, "participants", rec["participants"], integer=True, minimum=1)
    strides = number(where, "strides", rec["strides"], integer=True, minimum=1)
    seed = number(where, "seed", rec["seed"], integer=True, minimum=0)
    if seed > MAX_SEED:
        raise ValueError(f"{where}: seed = {seed}: must be 0 to {MAX_SEED}")
    try:
        exp = Experiment.from_dict(rec["experiment_spec"], f"{where}: experiment_spec")
    except ImportError as err:
        raise ValueError(f"{where}: the experiment imports {err.name!r}, which cannot be "
                         "imported (put its folder on PYTHONPATH)") from None
    if not isinstance(rec["overrides"], dict):
        raise ValueError(f"{where}: overrides: expected an object of parameter values")
    overrides = {k: v if isinstance(v, list) else number(where, f"overrides {k}", v)
                 for k, v in rec["overrides"].items()}
    _check_recorded(where, rec, exp, overrides, participants, seed)
    return exp, overrides, participants, seed, strides


def _check_recorded(where, rec, exp, overrides, participants, seed) -> None:
    """ValueError if a recorded field differs from what the rerun fields give."""
    from ..model.params import flat_params, validate_params
    from ..population.streams import participant_keys
    from ..workflows.variability import text

    def edited(field, detail):
        raise ValueError(f"{where}: {field} differs from what {', '.join(RERUN_FIELDS)} give "
                         f"({detail}); --from reruns from those fields only: edit them "
                         "instead")

    try:
        validate_params(exp.params(**overrides))
    except ValueError as err:
        raise ValueError(f"{where}: overrides: {err}") from None
    if "learning_rate_spread" in rec and rec["learning_rate_spread"] != exp.learning_rate_spread:
        edited("learning_rate_spread", f"{rec['learning_rate_spread']!r}, the spec's "
                                       f"{exp.learning_rate_spread!r}")
    if "vary" in rec and rec["vary"] != {k: text(v) for k, v in sorted(exp.varied.items())}:
        edited("vary", f"{rec['vary']!r}")
    if "settings" in rec:
        params, _ = exp.population(participant_keys(seed, participants), **overrides)
        given = rec["settings"]
        if not isinstance(given, dict):
            edited("settings", "not an object")
        for k, v in flat_params(params).items():
            if k not in given:
                edited("settings", f"{k} is missing")
            try:
                same = np.array_equal(np.asarray(given[k], float), np.asarray(v, float),
                                      equal_nan=True)
            except (TypeError, ValueError):
                same = False
            if not same:
                edited(f"settings {k}", f"{given[k]!r}")
        extra = sorted(set(given) - set(flat_params(params)))
        if extra:
            edited("settings", f"unknown parameter {extra[0]!r}")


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
