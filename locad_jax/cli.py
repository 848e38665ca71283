"""The ``locad`` command: list experiments and run them for a population.

    locad experiments
    locad run EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--set NAME=VALUE ...] [--vary NAME=DIST ...] [--out DIR]
    locad run --from RUN.json [--out DIR]
    locad sweep NAME|SPEC.toml [--out DIR] [--chunk-rows N] [--vary NAME=DIST ...]
                [--scheduler ADDRESS | --workers N]
    locad params
    locad report [--participants N] [--seed S] [--vary NAME=DIST ...] [--out DIR]
    locad claims [--grid SPEC] [--participants N] [--strides N] [--out DIR] [--scheduler ADDRESS | --workers N]
    locad compare EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--theories A,B,...] [--out DIR]
    locad fit OBSERVED.csv --experiment NAME --fit NAME[,NAME...] [--strides N]
              [--seed S] [--participants-model K] [--out DIR]

The command is thin: check the input and the output folder, build the
experiment, call :mod:`runner`, write the table, run record and figure
atomically. Bad input gives one line (``locad: error: ...``, exit 2) before
anything runs; Ctrl-C gives one line (exit 130). JAX, pandas and matplotlib
are imported only by the commands that simulate, so ``locad experiments`` and
``locad --help`` start at once. JAX's persistent compilation cache is on
(``$XDG_CACHE_HOME/locad_jax/jax``, else ``~/.cache/locad_jax/jax``) unless
``--no-compile-cache`` or ``LOCAD_NO_COMPILE_CACHE=1``.
"""

import argparse
import contextlib
import datetime
import json
import os
import shlex
import sys

import numpy as np

from . import __version__

DEFAULT_PARTICIPANTS = 8


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with a line saying what was kept and how to go on."""


def parse_sets(items) -> dict:
    """``["NAME=VALUE", ...]`` to ``{name: value}`` by the parameter tree's names.

    A parameter with a shape takes comma-separated numbers in row-major order
    (``gains=0.28,-0.029,...``, 8 of them). Ranges are checked later, with the
    experiment's settings. ValueError names the bad item.
    """
    from .params import specs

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


def _positive(flag, value):
    if value is not None and value < 1:
        raise ValueError(f"{flag}={value}: must be >= 1")


def compile_cache(args) -> str | None:
    """Turn on JAX's persistent compilation cache unless switched off; returns its folder.
    Also splits CPU work over ``--devices`` host devices when given (before JAX starts)."""
    import jax

    if getattr(args, "devices", None) is not None:
        from .compiler import use_cpu_devices
        use_cpu_devices(args.devices)
    if args.no_compile_cache or os.environ.get("LOCAD_NO_COMPILE_CACHE", "") not in ("", "0"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "locad_jax", "jax")
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder


def falls_text(fallen, fall_stride, shown: int = 5) -> str:
    """``falls: 2 of 8 (participant 3 at stride 17, ...)``: the first ``shown``, then a count."""

    idx = np.flatnonzero(fallen)
    if not len(idx):
        return "falls: 0"
    first = ", ".join(f"participant {i} at stride {int(fall_stride[i])}" for i in idx[:shown])
    more = f" and {len(idx) - shown} more" if len(idx) > shown else ""
    return f"falls: {len(idx)} of {len(fallen)} ({first}{more})"


def summary(exp, df, wall, participants, n_strides, fallen, fall_stride) -> str:
    """Short text summary: falls, wall time, per-phase headline measures."""
    lines = [f"{exp.name} ({exp.alias or 'user'}, {exp.figure}): {participants} participants x "
             f"{n_strides} strides in {wall:.1f} s, {falls_text(fallen, fall_stride)}"]
    col, name, fmt = (("stride_frequency_hz", "stride frequency (Hz)", "{:.4f}") if exp.tied else
                      ("step_length_asymmetry", "step length asymmetry", "{:+.3f}"))
    walking = df[~df.fallen]
    med = walking.groupby("stride")[[col, "energy_rate"]].median()
    phases = walking.groupby("stride")["phase"].first()
    lines.append(f"  population medians of {name} and energy rate, first 5 -> last 50 strides:")
    if fallen.any():
        lines.append(f"  warning: {int(fallen.sum())} participants fell; the medians are over "
                     "the survivors at each stride only")
    for label in dict.fromkeys(phases):
        idx = phases.index[phases == label]
        if label == "ramp" or len(idx) == 0:
            continue
        a, b = med.loc[idx[:5], col].mean(), med.loc[idx[-50:], col].mean()
        ea, eb = med.loc[idx[:5], "energy_rate"].mean(), med.loc[idx[-50:], "energy_rate"].mean()
        lines.append(f"  {label:>16}: {fmt.format(a)} -> {fmt.format(b)}   "
                     f"energy {ea:.4f} -> {eb:.4f}")
    return "\n".join(lines)


def _read_run(path) -> dict:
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


def _population_args(args, exp):
    """``(participants, seed, strides)`` of ``--participants``, ``--seed``, ``--strides``,
    with the defaults (16, 0, the experiment's strides)."""
    return (DEFAULT_PARTICIPANTS if args.participants is None else args.participants,
            0 if args.seed is None else args.seed,
            exp.n_strides if args.strides is None else args.strides)


def _default_out(name: str) -> str:
    """``runs/NAME-<timestamp>``."""
    return os.path.join("runs", f"{name}-" + datetime.datetime.now().strftime("%Y%m%d-%H%M%S"))


def cmd_run(args):
    if args.from_run:
        given = [f for f, v in (("EXPERIMENT", args.experiment), ("--set", args.set),
                                ("--participants", args.participants), ("--seed", args.seed),
                                ("--strides", args.strides)) if v is not None]
        if given:
            raise ValueError(f"--from: {given[0]} comes from the file; give only --out or --quiet")
        rec = _read_run(args.from_run)
        from .experiments import Experiment

        try:
            exp = Experiment.from_dict(rec["experiment_spec"])
            overrides = {k: v if isinstance(v, list) else float(v)
                         for k, v in rec["overrides"].items()}
        except (KeyError, TypeError, AttributeError) as err:
            raise ValueError(f"--from {args.from_run}: experiment_spec or overrides is "
                             f"malformed ({type(err).__name__}: {err})") from None
        participants, seed, n_strides = rec["participants"], rec["seed"], rec["strides"]
        if args.vary:
            raise ValueError("--from: --vary comes from the file; give only --out or --quiet")
    elif args.experiment is None:
        raise ValueError("give an EXPERIMENT (see `locad experiments`) or --from RUN.json")
    else:
        _positive("--participants", args.participants)
        _positive("--strides", args.strides)
        from .experiments import find

        exp = find(args.experiment)
        overrides = parse_sets(args.set)
        exp = _with_vary(exp, args.vary, overrides)
        participants, seed, n_strides = _population_args(args, exp)
    out = args.out or _default_out(exp.name)
    check_out(out)
    compile_cache(args)
    import jax
    import jaxlib

    from . import plots, runner, writing
    from .params import flat_params, validate_params
    from .table import column_metadata

    validate_params(exp.params(**overrides))
    try:
        res = runner.run(exp, participants, seed, n_strides, overrides, progress=not args.quiet)
    except KeyboardInterrupt:
        raise Interrupted("during the simulation; no files were written") from None
    df = res.table(exp.protocol)
    writing.write_parquet(df, os.path.join(out, "strides.parquet"),
                          column_metadata(df.columns, exp.varied_names))
    fig = plots.save_panels(df, exp, os.path.join(out, f"{exp.name}.png"), overrides)
    from .variability import text as vary_text
    writing.write_json({
        "command": ["locad", *args.argv], "experiment": exp.name, "alias": exp.alias,
        "figure": exp.figure, "experiment_spec": exp.to_dict(), "overrides": overrides,
        "settings": {k: np.asarray(v).tolist() for k, v in flat_params(res.params).items()},
        "learning_rate_spread": exp.learning_rate_spread,
        "vary": {k: vary_text(v) for k, v in sorted(exp.varied.items())}, "seed": seed,
        "participants": participants, "strides": n_strides, "version": __version__,
        "versions": {"locad_jax": __version__, "jax": jax.__version__,
                     "jaxlib": jaxlib.__version__, "numpy": np.__version__,
                     "python": sys.version.split()[0]},
        "wall_s": res.wall_s, "falls": int(res.fallen.sum()),
        "fall_strides": {int(i): int(res.fall_stride[i]) for i in np.flatnonzero(res.fallen)},
    }, os.path.join(out, "run.json"))
    print(summary(exp, df, res.wall_s, participants, n_strides, res.fallen, res.fall_stride))
    print(f"wrote {out}/strides.parquet, run.json, {os.path.basename(fig)}")


def _with_vary(exp, items, overrides=None):
    """``exp`` with the ``--vary NAME=DIST`` distributions, validated against the
    parameters' ranges at the experiment's values (with ``overrides``)."""
    if not items:
        return exp
    from .experiments import _validate_vary
    from .variability import parse_items

    exp = exp.with_vary(parse_items(items))
    _validate_vary(exp, **(overrides or {}))
    return exp


def cmd_report(args):
    out = args.out or _default_out("report")
    if args.participants < 3:
        raise ValueError(f"--participants={args.participants}: a t-test needs at least 3 per group")
    check_out(out)
    compile_cache(args)
    from .analysis.report import run_report
    from .variability import parse_items

    vary = parse_items(args.vary)
    try:
        table = run_report(out, args.participants, args.seed, progress=not args.quiet,
                           vary=vary)
    except KeyboardInterrupt:
        cmd = shlex.join(["locad", "report", "--participants", str(args.participants),
                          "--seed", str(args.seed), "--out", out]
                         + [a for v in args.vary or [] for a in ("--vary", v)])
        raise Interrupted(f"groups already simulated are kept in {out}/groups; resume with: "
                          f"{cmd}") from None
    for _, r in table.iterrows():
        flag = "agrees" if r.agrees else "DIFFERS"
        print(f"{r.comparison[:64]:64s} p={r.p_value:<9.3g} paper: {r.paper_direction:26s} "
              f"found: {r.found_direction:26s} {flag}")
    print(f"{int(table.agrees.sum())}/{len(table)} directions agree with the paper")
    print(f"wrote {out}/report.md, table_s1.csv, comparisons.png")


def cmd_claims(args):
    _positive("--participants", args.participants)
    _positive("--strides", args.strides)
    _positive("--chunk-rows", args.chunk_rows)
    _check_cluster(args)
    from .analysis import claims

    grid = claims.grid_path(args.grid)
    spec = claims.load_grid(grid)
    if (args.participants or spec.get("participants", 8)) < 3:
        raise ValueError("--participants: a t-test needs at least 3 per group")
    out = args.out or _default_out("claims")
    check_out(out)
    cache = compile_cache(args)
    try:
        with _sweep_options(args, cache) as options:
            table, figs = claims.run_claims(grid, os.path.abspath(out) if options else out,
                                            args.participants, args.strides,
                                            progress=not args.quiet, chunk_rows=args.chunk_rows,
                                            done_only=args.done_only, **options)
    except KeyboardInterrupt:
        cmd = ["locad", "claims", "--grid", grid, "--out", out]
        for flag, v in (("--participants", args.participants), ("--strides", args.strides),
                        ("--chunk-rows", args.chunk_rows)):
            if v is not None:
                cmd += [flag, str(v)]
        cmd += _cluster_flags(args)
        raise Interrupted(f"sweeps already run are kept in {out}/sweeps; resume with: "
                          f"{shlex.join(cmd)}") from None
    s = claims.summary(table, [c for c in table.columns[1:table.columns.get_loc("figure")]])
    for k in ("everywhere", "in part", "nowhere", "no data"):
        print(f"agrees {k} ({len(s[k])}): " + ("; ".join(s[k]) or "none"))
    print(f"wrote {out}/claims.csv, claims.md and {len(figs)} heat maps")


def parse_theories(text) -> list:
    """``"a,b"`` to ``["a", "b"]`` (None: every registered theory); ValueError names
    ``--theories`` and the known theories."""
    from .theories import THEORIES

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


def cmd_compare(args):
    _positive("--participants", args.participants)
    _positive("--strides", args.strides)
    from .experiments import find

    names = parse_theories(args.theories)
    exp = find(args.experiment)
    participants, seed, n_strides = _population_args(args, exp)
    out = args.out or _default_out(f"compare-{exp.name}")
    check_out(out)
    compile_cache(args)
    from . import compare

    try:
        res = compare.run_compare(exp, names, participants, seed, n_strides,
                                  progress=not args.quiet)
    except KeyboardInterrupt:
        raise Interrupted("during the simulation; no files were written") from None
    paths = compare.write(res, exp, out, {"command": ["locad", *args.argv], "seed": seed,
                                          "participants": participants, "strides": n_strides,
                                          "version": __version__})
    cols = ["theory", "initial_transient", "final_asymmetry", "after_effect",
            "energy_change_percent", "energy_monotonicity", "time_constant", "falls"]
    print(f"compare {exp.name}: {len(names)} theories x {participants} participants x "
          f"{n_strides} strides in {res.wall_s:.1f} s")
    print(res.table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"wrote {out}/" + ", ".join(os.path.basename(p) for p in paths))


def _cluster_options(p) -> None:
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks as tasks on the Dask "
                   "cluster of this scheduler (e.g. tcp://10.0.0.5:8786); --out must be a "
                   "folder every worker can write (pip install 'locad_jax[cluster]')")
    p.add_argument("--workers", type=int, metavar="N", help="run the chunks on a local Dask "
                   "cluster of N worker processes (one thread each)")


def _check_cluster(args) -> None:
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("give one of --scheduler ADDRESS or --workers N, not both")
    if args.workers is not None:
        _positive("--workers", args.workers)


@contextlib.contextmanager
def _sweep_options(args, cache):
    """``run_sweep`` keyword arguments: a Dask client for --scheduler/--workers, else none."""
    if args.scheduler is None and args.workers is None:
        yield {}
        return
    from . import cluster

    with cluster.connect(args.scheduler, args.workers) as client:
        yield {"client": client, "compile_cache_dir": cache}


def _cluster_flags(args) -> list:
    return (["--scheduler", args.scheduler] if args.scheduler else []) + \
        (["--workers", str(args.workers)] if args.workers else [])


def cmd_sweep(args):
    _positive("--chunk-rows", args.chunk_rows)
    _check_cluster(args)
    from . import sweep, sweeps
    from .variability import parse_items, text

    args.spec = sweeps.path(args.spec)
    vary = {k: text(d) for k, d in parse_items(args.vary).items()}   # plain data in the spec
    spec = sweep.load_spec(args.spec, vary)
    name = spec.get("name") or os.path.splitext(os.path.basename(args.spec))[0].replace("_", "-")
    out = args.out or os.path.join("runs", f"sweep-{name}")
    check_out(out)
    cache = compile_cache(args)
    from .analysis import sensitivity

    try:
        with _sweep_options(args, cache) as options:
            sweep.run_sweep(args.spec, os.path.abspath(out) if options else out,
                            progress=not args.quiet, chunk_rows=args.chunk_rows, vary=vary,
                            **options)
    except KeyboardInterrupt:
        man = os.path.join(out, "manifest.json")
        done, total = 0, "?"
        if os.path.exists(man):
            with open(man) as f:
                m = json.load(f)
            done, total = len(m["chunks"]), m["n_chunks"]
        cmd = ["locad", "sweep", args.spec, "--out", out]
        cmd += [a for v in args.vary or [] for a in ("--vary", v)]
        if args.chunk_rows:
            cmd += ["--chunk-rows", str(args.chunk_rows)]
        cmd += _cluster_flags(args)
        raise Interrupted(f"{done} of {total} chunks done in {out}; resume with: "
                          f"{shlex.join(cmd)}") from None
    df = sweep.load(out)
    figs = sensitivity.figures(df, out, title=f"sweep {name} ({spec['experiment']})")
    falls = df.groupby(["point", "participant"]).fallen.any()
    print(f"sweep {name}: {len(spec['points'])} points x {spec['participants']} participants, "
          f"falls: {int(falls.sum())} of {len(falls)}")
    print(f"wrote {out}/strides/ (Parquet dataset), manifest.json, "
          + ", ".join(os.path.basename(f) for f in figs))


def cmd_fit(args):
    for flag, v in (("--strides", args.strides), ("--participants-model", args.participants_model),
                    ("--starts", args.starts), ("--iterations", args.iterations)):
        _positive(flag, v)
    from .experiments import find
    from .fitting import load_observed, transforms

    names = [n.strip() for n in args.fit.split(",")]
    transforms(names)
    exp = find(args.experiment)
    observed = load_observed(args.observed)
    out = args.out or _default_out(f"fit-{exp.name}")
    check_out(out)
    compile_cache(args)
    from . import fitting

    try:
        res = fitting.fit(observed, exp, names, n_strides=args.strides, seed=args.seed,
                          participants_model=args.participants_model, starts=args.starts,
                          iterations=args.iterations, progress=not args.quiet)
    except KeyboardInterrupt:
        raise Interrupted("during the fit; no files were written") from None
    paths = fitting.write(res, out, {"command": ["locad", *args.argv],
                                     "observed": os.path.abspath(args.observed)})
    print(f"fit {exp.name}: {len(res.participants)} participants, "
          f"{res.info['strides']} strides, K={args.participants_model}, "
          f"{res.iterations} iterations in {res.info['wall_s']:.1f} s")
    for n in res.names:
        lo, hi = res.ci[n]
        print(f"  {n}: group {res.values[n]:.4g} (95% CI {lo:.4g} .. {hi:.4g}), "
              f"participants {', '.join(f'{v:.3g}' for v in res.participants[n])}")
    print(f"  group loss {res.loss:.3g}, converged: {res.converged}")
    print(f"wrote {out}/" + ", ".join(os.path.basename(p) for p in paths))


def cmd_params(args):
    from .params import describe

    print(describe())


def cmd_experiments(args):
    from . import experiments

    for e in experiments.REGISTRY.values():
        print(f"{e.name:32s} {e.figure:20s} {e.description}" + (f"  [{e.alias}]" if e.alias else ""))


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows defaults, except None ones (those say in their help what they default to)."""

    def _get_help_string(self, action):
        return action.help if action.default is None else super()._get_help_string(action)


VARY_HELP = ("draw a parameter per participant (repeatable): lognormal:CV (mean at the "
             "nominal value), normal:SD or normal:PCT%% (unbounded parameters only), "
             "truncnormal:SD[:LO:HI] (truncated to the parameter's range), uniform:LO:HI, "
             "or none; e.g. learning_rate=lognormal:0.25 (replaces the release's learning-rate "
             "spread); recorded as a column named after the parameter")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="locad", formatter_class=_Help,
                                 description="LocAd locomotor adaptation simulator")
    ap.add_argument("--version", action="version", version=f"locad_jax {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    jax_opts = argparse.ArgumentParser(add_help=False)
    jax_opts.add_argument("--no-compile-cache", action="store_true",
                          help="do not use JAX's persistent compilation cache "
                               "(also: LOCAD_NO_COMPILE_CACHE=1)")
    jax_opts.add_argument("--quiet", action="store_true", help="no progress bar")
    jax_opts.add_argument("--devices", type=int, metavar="N",
                          help="split each population over N CPU devices, one per core to "
                               "use (default: 1; the numbers are the same, bitwise)")

    def command(name, fn, help, **kw):
        p = sub.add_parser(name, help=help, description=help, formatter_class=_Help, **kw)
        p.set_defaults(fn=fn)
        return p

    command("experiments", cmd_experiments, "list the experiments")
    command("params", cmd_params, "list the parameters (--set NAME=VALUE, sweeps): defaults, "
            "ranges, shapes, units")
    r = command("run", cmd_run, "simulate an experiment for a population", parents=[jax_opts])
    r.add_argument("experiment", nargs="?", help="a name or release alias (see `locad "
                   "experiments`) or a .toml file")
    r.add_argument("--from", dest="from_run", metavar="RUN.json",
                   help="rerun the run recorded in a run.json (same experiment, settings, "
                        "seed, participants and strides: the same table, bitwise)")
    r.add_argument("--participants", type=int, help=f"population size (default: "
                                                    f"{DEFAULT_PARTICIPANTS})")
    r.add_argument("--seed", type=int, help="seed of the participants' noise (default: 0)")
    r.add_argument("--strides", type=int, help="strides to simulate (default: the "
                                               "experiment's)")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (e.g. learning_rate=2e-4); repeatable; the "
                        "settable NAMEs, with defaults and ranges, are listed by `locad params`")
    r.add_argument("--out", help="output folder (default: runs/<experiment>-<timestamp>)")
    r.add_argument("--vary", action="append", metavar="NAME=DIST", help=VARY_HELP)
    sw = command("sweep", cmd_sweep, "run (or resume) a parameter sweep from a TOML spec",
                 parents=[jax_opts])
    sw.add_argument("spec", help="a shipped sweep by name (feedback-gains, learning-rate, "
                    "memory-rate, sensory-noise) or a TOML spec file")
    sw.add_argument("--out", help="output folder (default: runs/sweep-<name>)")
    sw.add_argument("--chunk-rows", type=int, help="rows (point x participant) per chunk "
                    "(default: from the spec's memory budget); the numbers do not depend on it")
    sw.add_argument("--vary", action="append", metavar="NAME=DIST",
                    help=VARY_HELP.replace("(repeatable)", "at every point, added to the spec's "
                                           "[vary] (repeatable)"))
    _cluster_options(sw)
    rp = command("report", cmd_report, "Supplementary Table 1: group comparisons",
                 parents=[jax_opts])
    rp.add_argument("--participants", type=int, default=16, help="participants per group")
    rp.add_argument("--seed", type=int, default=0, help="seed of the participants' noise")
    rp.add_argument("--out", help="output folder (default: runs/report-<timestamp>)")
    rp.add_argument("--vary", action="append", metavar="NAME=DIST",
                    help=VARY_HELP.replace("(repeatable)", "in every group (repeatable)"))
    cl = command("claims", cmd_claims, "claims atlas: every Table S1 and phenomena claim over "
                 "a grid of settings (claims.csv, a heat map per claim)", parents=[jax_opts])
    cl.add_argument("--grid", default="claims-coarse", help="a grid spec (TOML) or a shipped "
                    "one by name (sweeps/claims/claims_coarse.toml: 8 points, 8 participants)")
    cl.add_argument("--out", help="output folder (default: runs/claims-<timestamp>)")
    cl.add_argument("--participants", type=int, help="participants per group and point "
                    "(default: the grid spec's)")
    cl.add_argument("--strides", type=int, help="cap on every experiment's strides (default: "
                    "the experiments' own); claims whose phases are not reached get "
                    "'insufficient data'")
    cl.add_argument("--chunk-rows", type=int, help="rows per sweep chunk (default: from the "
                    "memory budget); the numbers do not depend on it")
    cl.add_argument("--done-only", action="store_true", help="simulate nothing: evaluate the "
                    "claims whose sweeps in --out are complete (an atlas still running)")
    _cluster_options(cl)
    cp = command("compare", cmd_compare, "run one protocol under each theory (energy, "
                 "symmetry, ...): compare.csv and one figure", parents=[jax_opts])
    cp.add_argument("experiment", help="a name or release alias (see `locad experiments`) or "
                    "a .toml file")
    cp.add_argument("--participants", type=int, help=f"population size per theory (default: "
                                                     f"{DEFAULT_PARTICIPANTS})")
    cp.add_argument("--seed", type=int, help="seed of the participants' noise (default: 0)")
    cp.add_argument("--strides", type=int, help="strides to simulate (default: the "
                                                "experiment's)")
    cp.add_argument("--theories", metavar="A,B", help="comma-separated theory names (default: "
                    "all registered; docs/COMPARE.md lists them)")
    cp.add_argument("--out", help="output folder (default: runs/compare-<experiment>-"
                                  "<timestamp>)")
    ft = command("fit", cmd_fit, "fit parameters to observed step length asymmetry "
                 "curves, per participant and for the group: fit.json, fits.csv, fit.png",
                 parents=[jax_opts])
    ft.add_argument("observed", metavar="OBSERVED.csv", help="columns participant, stride "
                    "(0-based), step_length_asymmetry; other columns are ignored, empty "
                    "values skipped")
    ft.add_argument("--experiment", required=True, help="the protocol and settings the "
                    "participants walked: a name or alias (see `locad experiments`) or a "
                    ".toml file")
    ft.add_argument("--fit", default="learning_rate", metavar="NAME[,NAME...]",
                    help="scalar parameters to fit (see `locad params`)")
    ft.add_argument("--strides", type=int, help="strides simulated (default: up to the last "
                    "observed stride)")
    ft.add_argument("--seed", type=int, default=0, help="seed of the model participants' "
                    "noise (common random numbers)")
    ft.add_argument("--participants-model", type=int, default=8, metavar="K",
                    help="simulated participants averaged into the model curve")
    ft.add_argument("--starts", type=int, default=3, help="starting points of the group fit")
    ft.add_argument("--iterations", type=int, default=40, help="Adam iterations")
    ft.add_argument("--out", help="output folder (default: runs/fit-<experiment>-<timestamp>)")
    return ap


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(argv)
    args.argv = argv
    try:
        args.fn(args)
    except (ValueError, OSError) as err:
        print(f"locad: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"locad: interrupted: {err or 'files already written are complete'}",
              file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
