"""The ``locad`` commands: each checks its input, calls the workflow, prints what it wrote.

Every command follows the same order: check the arguments (one
``ValueError`` line, exit 2, before anything runs), choose and check the
output folder, set up JAX (compile cache, CPU devices), run the workflow,
write atomically, print a summary. Ctrl-C gives one line saying what was
kept (exit 130). JAX, pandas and matplotlib are imported only by the
commands that simulate.
"""

import contextlib
import json
import os
import shlex
import sys

from .. import __version__
from .arguments import (check_cluster, check_memory, check_out, check_seed, cluster_flags,
                        default_out, parse_bounds, parse_sets, parse_theories, population_args,
                        positive, read_run, with_vary)


#: Exit status of ``locad run`` when every participant fell (its files are still written).
EXIT_ALL_FELL = 3


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with a line saying what was kept and how to go on."""


def compile_cache(args) -> str | None:
    """Turn on JAX's persistent compilation cache and the cache of the model's programs
    (:mod:`locad_jax.numerics.programs`) unless switched off; returns JAX's folder.
    Also splits CPU work over ``--devices`` host devices when given, else (``run``,
    ``sweep``) over one per core if JAX has not started yet in this process."""
    import jax

    from .. import _backend_started
    from ..numerics import programs
    from ..numerics.compiler import use_cpu_devices

    if getattr(args, "devices", None) is not None:
        use_cpu_devices(args.devices)
    elif getattr(args, "every_core", False) and not _backend_started():
        use_cpu_devices()
    if args.no_compile_cache or os.environ.get("LOCAD_NO_COMPILE_CACHE", "") not in ("", "0"):
        programs.use(None)
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "locad_jax", "jax")
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    programs.use(os.path.join(base, "locad_jax", "programs"))
    return folder


def start(args, name: str, program: str | None = None) -> tuple:
    """The prologue after a command's own checks: ``(out, compile cache folder)``; the
    output folder (``--out`` or ``runs/NAME-<timestamp>``) is checked, JAX set up, and
    the cached ``program`` used last (a name of :mod:`locad_jax.numerics.programs`)
    starts loading in a thread while the command imports and prepares the rest."""
    out = default_out(name) if args.out is None else args.out
    check_out(out)
    cache = compile_cache(args)
    if program is not None:
        from ..numerics import programs

        programs.load_recent(program)
    return out, cache


@contextlib.contextmanager
def writing_results(out: str):
    """Ctrl-C while the results are written waits until they are (a second Ctrl-C
    stops at once); then one line says so."""
    import signal

    asked = []

    def handler(signum, frame):
        if asked:
            raise Interrupted(f"while writing the results; {out} may lack some files")
        asked.append(True)
        print("locad: writing the results first (Ctrl-C again to stop now)", file=sys.stderr)

    try:
        old = signal.signal(signal.SIGINT, handler)
    except ValueError:   # not the main thread: nothing to defer
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if asked:
        raise Interrupted(f"after the simulation; every file was written to {out}")


def cmd_run(args):
    from ..workflows.experiments import find

    if args.from_run:
        given = [f for f, v in (("EXPERIMENT", args.experiment), ("--set", args.set),
                                ("--participants", args.participants), ("--seed", args.seed),
                                ("--strides", args.strides), ("--vary", args.vary),
                                ("--with", args.with_components)) if v is not None]
        if given:
            raise ValueError(f"--from: {given[0]} comes from the file; give only --out, "
                             "--quiet, --devices, --max-memory or --no-compile-cache")
        exp, overrides, participants, seed, n_strides = read_run(args.from_run)
    elif args.experiment is None:
        raise ValueError("give an EXPERIMENT (see `locad experiments`) or --from RUN.json")
    else:
        positive(participants=args.participants, strides=args.strides)
        check_seed(args.seed)
        exp = find(args.experiment)
        try:
            exp = exp.with_components(args.with_components or ())
        except ValueError as err:
            raise ValueError(f"--with: {err}") from None
        overrides = parse_sets(args.set)
        exp = with_vary(exp, args.vary, overrides)
        participants, seed, n_strides = population_args(args, exp)
    from ..model.config import Config, check_selected
    from ..model.params import validate_params

    validate_params(exp.params(**overrides))
    check_selected(Config(**exp.config), exp.params(**overrides))
    check_memory(args.max_memory, participants, n_strides,
                 f"--participants {participants} x --strides {n_strides}")
    out, _ = start(args, exp.name, program="population")
    from concurrent.futures import ThreadPoolExecutor

    from ..workflows import plots, runner, summary, writing
    from ..workflows.table import column_metadata

    try:
        res = runner.run(exp, participants, seed, n_strides, overrides, progress=not args.quiet)
    except KeyboardInterrupt:
        raise Interrupted("during the simulation; no files were written") from None
    with writing_results(out), ThreadPoolExecutor(1) as pool:
        df = res.table(exp.protocol)
        # the Parquet file is written (pyarrow, off the GIL) while the figure is drawn
        parquet = pool.submit(writing.write_parquet, df, os.path.join(out, "strides.parquet"),
                              column_metadata(df.columns, exp.varied_names))
        fig = plots.save_panels(df, exp, os.path.join(out, f"{exp.name}.png"), overrides)
        record = summary.run_record(["locad", *args.argv], exp, overrides, res, seed,
                                    participants, n_strides, df)
        writing.write_json(record, os.path.join(out, "run.json"))
        parquet.result()
    print(summary.summary(exp, df, res.wall_s, participants, n_strides, res.fallen,
                          res.fall_stride, record["fall_details"], record["warnings"]))
    print(f"wrote {out}/strides.parquet, run.json, {os.path.basename(fig)}")
    if res.fallen.all():
        print(f"locad: every participant fell (exit {EXIT_ALL_FELL})", file=sys.stderr)
        return EXIT_ALL_FELL


def cmd_report(args):
    check_seed(args.seed)
    if args.participants < 3:
        raise ValueError(f"--participants={args.participants}: a t-test needs at least 3 per group")
    out, _ = start(args, "report")
    from ..analysis.report import run_report
    from ..workflows.variability import parse_items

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
    positive(participants=args.participants, strides=args.strides, chunk_rows=args.chunk_rows)
    check_cluster(args)
    from ..analysis import claims

    grid = claims.grid_path(args.grid)
    spec = claims.load_grid(grid)
    if (args.participants or spec.get("participants", 8)) < 3:
        raise ValueError("--participants: a t-test needs at least 3 per group")
    out, cache = start(args, "claims")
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
        cmd += cluster_flags(args)
        raise Interrupted(f"sweeps already run are kept in {out}/sweeps; resume with: "
                          f"{shlex.join(cmd)}") from None
    s = claims.summary(table, [c for c in table.columns[1:table.columns.get_loc("figure")]])
    for k in ("everywhere", "in part", "nowhere", "no data"):
        print(f"agrees {k} ({len(s[k])}): " + ("; ".join(s[k]) or "none"))
    print(f"wrote {out}/claims.csv, claims.md and {len(figs)} heat maps")


def cmd_compare(args):
    positive(participants=args.participants, strides=args.strides)
    check_seed(args.seed)
    from ..workflows.experiments import find

    names = parse_theories(args.theories)
    exp = find(args.experiment)
    participants, seed, n_strides = population_args(args, exp)
    check_memory(args.max_memory, participants * len(names), n_strides,
                 f"--participants {participants} x {len(names)} theories x --strides "
                 f"{n_strides}")
    out, _ = start(args, f"compare-{exp.name}")
    from ..workflows import compare

    try:
        res = compare.run_compare(exp, names, participants, seed, n_strides,
                                  progress=not args.quiet)
    except KeyboardInterrupt:
        raise Interrupted("during the simulation; no files were written") from None
    paths = compare.write(res, exp, out, {"command": ["locad", *args.argv], "seed": seed,
                                          "participants": participants, "strides": n_strides,
                                          "version": __version__})
    cols = ["theory", "initial_transient", "final_asymmetry", "after_effect",
            "energy_change_percent", "energy_monotonicity", "time_constant", "falls",
            "implausible"]
    print(f"compare {exp.name}: {len(names)} theories x {participants} participants x "
          f"{n_strides} strides in {res.wall_s:.1f} s")
    print(res.table[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for _, r in res.table[res.table.implausible > 0].iterrows():
        print(f"  warning: {r.theory}: {r.implausible} of {participants} participants end "
              "outside human gait (column implausible, `locad docs theories`)")
    print(f"wrote {out}/" + ", ".join(os.path.basename(p) for p in paths))


@contextlib.contextmanager
def _sweep_options(args, cache):
    """``run_sweep`` keyword arguments: a Dask client for --scheduler/--workers, else none."""
    if args.scheduler is None and args.workers is None:
        yield {}
        return
    from ..workflows import cluster

    with cluster.connect(args.scheduler, args.workers) as client:
        yield {"client": client, "compile_cache_dir": cache}


def _summary_sweep(df, spec, name, out):
    """A summary sweep's cells (``cells.csv``) and heat maps of the fall probability over
    its last two numeric axes (a figure per value of the others, a panel per experiment)."""
    from ..analysis import cells as cl
    from ..workflows import writing

    axes = list(dict.fromkeys(k for p in spec["points"] for k in p))   # the spec's order
    table = cl.cells(df, axes)
    writing.write_csv(table, os.path.join(out, "cells.csv"))
    numeric = [a for a in axes if a != "experiment" and table[a].nunique() > 1]
    figs = (cl.heatmaps(table, out, numeric[-2], numeric[-1],
                        panels="experiment" if "experiment" in axes else None)
            if len(numeric) >= 2 else [])
    print(f"sweep {name}: {len(spec['points'])} cells x {spec['participants']} trials, "
          f"falls: {int(df.fallen.sum())} of {len(df)}")
    print(f"wrote {out}/" + ", ".join(["strides/ (Parquet: a row per trial)", "manifest.json",
                                       "cells.csv"] + [os.path.basename(f) for f in figs]))


def cmd_sweep(args):
    positive(chunk_rows=args.chunk_rows, participants=args.participants, strides=args.strides)
    check_seed(args.seed)
    check_cluster(args)
    from .. import sweeps
    from ..workflows import sweep
    from ..workflows.variability import parse_items, text

    args.spec = sweeps.path(args.spec)
    vary = {k: text(d) for k, d in parse_items(args.vary).items()}   # plain data in the spec
    population = {"participants": args.participants, "seed": args.seed, "strides": args.strides}
    spec = sweep.load_spec(args.spec, vary, population)
    name = spec.get("name") or os.path.splitext(os.path.basename(args.spec))[0].replace("_", "-")
    out = os.path.join("runs", f"sweep-{name}") if args.out is None else args.out
    check_out(out)
    cache = compile_cache(args)
    from ..analysis import sensitivity

    try:
        with _sweep_options(args, cache) as options:
            sweep.run_sweep(args.spec, os.path.abspath(out) if options else out,
                            progress=not args.quiet, chunk_rows=args.chunk_rows, vary=vary,
                            population=population, **options)
    except KeyboardInterrupt:
        man = os.path.join(out, "manifest.json")
        done, total = 0, "?"
        if os.path.exists(man):
            with open(man) as f:
                m = json.load(f)
            done, total = len(m["chunks"]), m["n_chunks"]
        cmd = ["locad", "sweep", args.spec, "--out", out]
        cmd += [a for v in args.vary or [] for a in ("--vary", v)]
        for flag, v in (("--participants", args.participants), ("--seed", args.seed),
                        ("--strides", args.strides), ("--chunk-rows", args.chunk_rows)):
            if v is not None:
                cmd += [flag, str(v)]
        cmd += cluster_flags(args)
        raise Interrupted(f"{done} of {total} chunks done in {out}; resume with: "
                          f"{shlex.join(cmd)}") from None
    df = sweep.load(out)
    if spec.get("output") == "summary":
        return _summary_sweep(df, spec, name, out)
    protocol = sweep.spec_experiment(spec, os.path.dirname(os.path.abspath(args.spec))).protocol
    figs = sensitivity.figures(df, out, title=f"sweep {name} ({spec['experiment']})",
                               protocol=protocol)
    falls = df.groupby(["point", "participant"]).fallen.any()
    print(f"sweep {name}: {len(spec['points'])} points x {spec['participants']} participants, "
          f"falls: {int(falls.sum())} of {len(falls)}")
    print(f"wrote {out}/" + ", ".join(["strides/ (Parquet dataset)", "manifest.json"]
                                      + [os.path.basename(f) for f in figs]))


def _fit_theories(args, exp, observed, energy):
    """``locad fit --theories``: the comparison's table, figure and record."""
    from ..workflows import theory_comparison

    names = [n.strip() for n in args.theories.split(",") if n.strip()]
    out, _ = start(args, f"theories-{exp.name}")
    try:
        table, fits = theory_comparison.compare(
            observed, exp, names, n_strides=args.strides, seed=args.seed,
            participants_model=args.participants_model, starts=args.starts,
            participant_starts=args.participant_starts,
            iterations=args.iterations, progress=not args.quiet, target=args.target,
            method=args.method, grid=args.grid, energy=energy, energy_onset=args.energy_onset,
            energy_weight=args.energy_weight)
    except KeyboardInterrupt:
        raise Interrupted("during the fits; no files were written") from None
    paths = theory_comparison.write(table, fits, out, {"command": ["locad", *args.argv],
                                                        "observed": os.path.abspath(args.observed)})
    print(f"theories for {exp.name}: {len(fits)} fitted to "
          f"{fits[names[0]].info['observed_participants']} participants, ranked by "
          "leave-one-participant-out error:")
    for _, r in table.iterrows():
        note = "" if r["rank"] == 1 else (f", p = {r.p_vs_best:.2g} vs the best"
                                          + (" (within the noise)" if r.within_noise else ""))
        print(f"  {r['rank']}. {r.theory}: held-out {r.held_out_mse:.4g}, in-sample "
              f"{r.in_sample_mse:.4g}, AIC {r.aic:.1f}, BIC {r.bic:.1f} ({r.parameters}){note}")
    print(f"wrote {out}/" + ", ".join(os.path.basename(p) for p in paths))


def cmd_fit(args):
    positive(strides=args.strides, participants_model=args.participants_model,
             starts=args.starts, participant_starts=args.participant_starts,
             iterations=args.iterations, grid=args.grid)
    from ..workflows import fitting
    from ..workflows.experiments import find

    if args.theories:
        from ..workflows import theories

        if args.start or args.bounds:
            raise ValueError("--start, --bounds: not with --theories (each theory's own "
                             "parameters start at the experiment's values)")
        for n in args.theories.split(","):
            theories.get(n.strip())
    names = [n.strip() for n in args.fit.split(",")]
    start_values = parse_sets(args.start, flag="--start")
    bounds = parse_bounds(args.bounds)
    fitting.transforms(names, bounds)
    unknown = sorted(set(start_values) - set(names))
    if unknown:
        raise ValueError(f"--start {unknown[0]}: not a fitted parameter (--fit {args.fit})")
    if (args.experiment is None) == (not args.condition):
        raise ValueError("locad fit: give --experiment NAME, or --condition LABEL=EXPERIMENT "
                         "for each condition (not both)")
    conds = None
    if args.condition:
        conds = {}
        for item in args.condition:
            label, sep, name = item.partition("=")
            if not sep or not label or not name:
                raise ValueError(f"--condition {item!r}: expected LABEL=EXPERIMENT")
            if label in conds:
                raise ValueError(f"--condition {label!r}: given twice")
            conds[label] = find(name)
    elif args.per_condition:
        raise ValueError("--per-condition: needs --condition LABEL=EXPERIMENT (several)")
    per_condition = [n.strip() for v in (args.per_condition or []) for n in v.split(",")]
    exp = find(args.experiment) if conds is None else next(iter(conds.values()))
    if args.target == "energy":
        observed = fitting.load_energy(args.observed, exp)
    else:
        observed = fitting.load_observed(args.observed, conds or exp, args.format,
                                         args.id_column, args.count_column, args.fast_leg)
    energy = None if args.energy is None else fitting.load_energy(args.energy, exp)
    if args.theories:
        if conds:
            raise ValueError("--theories with --condition: not supported yet (one experiment)")
        return _fit_theories(args, exp, observed, energy)
    out, _ = start(args, f"fit-{exp.name}")

    try:
        res = fitting.fit(observed, conds or exp, names, n_strides=args.strides, seed=args.seed,
                          participants_model=args.participants_model, starts=args.starts,
                          participant_starts=args.participant_starts,
                          iterations=args.iterations, start_values=start_values or None,
                          bounds=bounds or None, progress=not args.quiet,
                          target=args.target, method=args.method, grid=args.grid,
                          energy=energy, energy_onset=args.energy_onset,
                          energy_weight=args.energy_weight, per_condition=per_condition)
    except KeyboardInterrupt:
        raise Interrupted("during the fit; no files were written") from None
    paths = fitting.write(res, out, {"command": ["locad", *args.argv],
                                     "observed": os.path.abspath(args.observed),
                                     **({"energy_file": os.path.abspath(args.energy)}
                                        if args.energy else {})})
    print(f"fit {exp.name}: {len(res.participants)} participants, "
          f"{res.info['strides']} strides, K={args.participants_model}, {args.method}: "
          + (f"{res.info['grid_points']} grid cells" if args.method == "grid" else
             f"{res.iterations} {'generations' if args.method == 'cmaes' else 'iterations'}")
          + f" in {res.info['wall_s']:.1f} s")
    for n in res.names:
        lo, hi = res.ci[n]
        print(f"  {n}: group {res.values[n]:.4g} (95% CI {lo:.4g} .. {hi:.4g}), "
              f"participants {', '.join(f'{v:.3g}' for v in res.participants[n])}")
    print(f"  group loss {res.loss:.3g}, converged: {res.converged}")
    for w in res.info["warnings"]:
        print(f"  warning: {w}")
    print(f"wrote {out}/" + ", ".join(os.path.basename(p) for p in paths))


def cmd_params(args):
    from ..model.params import describe

    print(describe())


def cmd_components(args):
    from ..model import registry
    from ..model.component import SLOTS

    for slot in SLOTS.values():
        print(f"{slot.name} (Config.{slot.field}{', any number' if slot.many else ''}): {slot.doc}")
        for c in registry.components(slot.name):
            group = f"  [parameters: {c.group}.*]" if c.group else ""
            print(f"  {c.name:18s} {c.doc}{group}")


def cmd_selftest(args):
    compile_cache(args)
    from ..tools import selftest

    return selftest.run()


def cmd_experiments(args):
    from ..workflows import experiments

    release = [e for e in experiments.REGISTRY.values() if e.alias]
    beyond = [e for e in experiments.REGISTRY.values() if not e.alias]
    for title, group in ((f"The release's {len(release)} run types (release name in brackets):",
                          release),
                         (f"Beyond the release ({len(beyond)}: the paper's other experiments "
                          "and follow-ups):", beyond)):
        print(title)
        for e in group:
            print(f"  {e.name:32s} {experiments.paper_figure(e.figure):16s} {e.description}"
                  + (f"  [{e.alias}]" if e.alias else ""))


#: ``locad docs PAGE``: the pages an installed copy can print, as ``(module, name)`` of
#: the text or of the function that makes it (imported only for the page asked for).
DOC_PAGES = {"experiments": ("..workflows.experiments.formats", "EXPERIMENT_FORMAT"),
             "sweeps": ("..workflows.experiments.formats", "SWEEP_FORMAT"),
             "columns": ("..workflows.table", "columns_markdown"),
             "theories": ("..workflows.compare", "columns_markdown")}


def cmd_docs(args):
    import importlib

    module, name = DOC_PAGES[args.page]
    page = getattr(importlib.import_module(module, __package__), name)
    print(page() if callable(page) else page, end="")
