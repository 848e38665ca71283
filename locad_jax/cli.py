"""The ``locad`` command: list experiments and run them for a population.

    locad experiments
    locad run EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--set NAME=VALUE ...] [--out DIR]
    locad sweep SPEC.toml [--out DIR]
    locad report [--participants N] [--seed S] [--out DIR]

The command is thin: parse, build the experiment, call :mod:`runner`, write
the table, run record and figure atomically.
"""

import argparse
import datetime
import os
import sys

import numpy as np

from . import __version__, experiments, plots, runner, writing
from .params import PARAM_RANGES, flat_params
from .table import population_table


def parse_sets(items) -> dict:
    """``["NAME=VALUE", ...]`` to a dict of floats (ValueError names the bad item)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        name, value = (x.strip() for x in item.split("=", 1))
        if name not in PARAM_RANGES:
            raise ValueError(f"--set {name}: unknown parameter; known: {', '.join(PARAM_RANGES)}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--set {name}: value {value!r} is not a number") from None
    return out


def summary(exp, df, wall, participants, n_strides) -> str:
    """Short text summary: falls, wall time, per-phase headline measures."""
    falls = int(df.groupby("participant")["fallen"].any().sum())
    lines = [f"{exp.name} ({exp.alias or 'user'}, {exp.figure}): {participants} participants x "
             f"{n_strides} strides in {wall:.1f} s, falls: {falls}"]
    col, name, fmt = (("stride_frequency_hz", "stride frequency (Hz)", "{:.4f}") if exp.tied else
                      ("step_length_asymmetry", "step length asymmetry", "{:+.3f}"))
    med = df.groupby("stride")[[col, "energy_rate"]].median()
    phases = df.groupby("stride")["phase"].first()
    lines.append(f"  population medians of {name} and energy rate, first 5 -> last 50 strides:")
    for label in dict.fromkeys(phases):
        idx = phases.index[phases == label]
        if label == "ramp" or len(idx) == 0:
            continue
        a, b = med.loc[idx[:5], col].mean(), med.loc[idx[-50:], col].mean()
        ea, eb = med.loc[idx[:5], "energy_rate"].mean(), med.loc[idx[-50:], "energy_rate"].mean()
        lines.append(f"  {label:>16}: {fmt.format(a)} -> {fmt.format(b)}   "
                     f"energy {ea:.4f} -> {eb:.4f}")
    return "\n".join(lines)


def _experiment(name):
    return experiments.load_toml(name) if name.endswith(".toml") else experiments.get(name)


def cmd_run(args):
    exp = _experiment(args.experiment)
    overrides = parse_sets(args.set)
    n_strides = args.strides or exp.n_strides
    if args.participants < 1:
        raise ValueError(f"--participants={args.participants}: must be >= 1")
    if n_strides < 1:
        raise ValueError(f"--strides={n_strides}: must be >= 1")
    res = runner.run(exp, args.participants, args.seed, n_strides, overrides,
                     progress=not args.quiet)
    df = population_table(res.records, res.strides, exp.protocol, exp.protocol.leg_length)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or os.path.join("runs", f"{exp.name}-{stamp}")
    writing.write_parquet(df, os.path.join(out, "strides.parquet"))
    fig = plots.save_panels(df, exp, os.path.join(out, f"{exp.name}.png"))
    writing.write_json({
        "experiment": exp.name, "alias": exp.alias, "figure": exp.figure,
        "settings": {k: np.asarray(v).tolist() for k, v in flat_params(res.params).items()},
        "learning_rate_spread": exp.learning_rate_spread, "seed": args.seed,
        "participants": args.participants, "strides": n_strides, "version": __version__,
        "wall_s": res.wall_s, "falls": int(res.fallen.sum()),
        "fall_strides": {int(i): int(res.fall_stride[i]) for i in np.flatnonzero(res.fallen)},
    }, os.path.join(out, "run.json"))
    print(summary(exp, df, res.wall_s, args.participants, n_strides))
    print(f"wrote {out}/strides.parquet, run.json, {os.path.basename(fig)}")


def cmd_report(args):
    from analysis.report import run_report

    out = args.out or os.path.join("runs", "report-" + datetime.datetime.now().strftime(
        "%Y%m%d-%H%M%S"))
    table = run_report(out, args.participants, args.seed, progress=not args.quiet)
    for _, r in table.iterrows():
        flag = "agrees" if r.agrees else "DIFFERS"
        print(f"{r.comparison[:64]:64s} p={r.p_value:<9.3g} paper: {r.paper_direction:26s} "
              f"found: {r.found_direction:26s} {flag}")
    print(f"{int(table.agrees.sum())}/{len(table)} directions agree with the paper")
    print(f"wrote {out}/report.md, table_s1.csv, comparisons.png")


def cmd_sweep(args):
    from analysis import sensitivity

    from . import sweep

    spec = sweep.load_spec(args.spec)
    name = spec.get("name") or os.path.splitext(os.path.basename(args.spec))[0]
    out = args.out or os.path.join("runs", f"sweep-{name}")
    sweep.run_sweep(args.spec, out, progress=not args.quiet, chunk_rows=args.chunk_rows)
    df = sweep.load(out)
    figs = sensitivity.figures(df, out)
    falls = df.groupby(["point", "participant"]).fallen.any()
    print(f"sweep {name}: {len(spec['points'])} points x {spec['participants']} participants, "
          f"falls: {int(falls.sum())}")
    print(f"wrote {out}/strides/ (Parquet dataset), manifest.json, "
          + ", ".join(os.path.basename(f) for f in figs))


def cmd_experiments(args):
    for e in experiments.REGISTRY.values():
        print(f"{e.name:32s} {e.figure:20s} {e.description}  [{e.alias}]")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="locad", description="LocAd locomotor adaptation simulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("experiments", help="list the experiments").set_defaults(fn=cmd_experiments)
    r = sub.add_parser("run", help="simulate an experiment for a population")
    r.add_argument("experiment", help="a name or release alias (see `locad experiments`) "
                   "or a .toml file")
    r.add_argument("--participants", type=int, default=8)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--strides", type=int, default=None, help="default: the experiment's")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (e.g. learning_rate=2e-4); repeatable")
    r.add_argument("--out", default=None, help="default: runs/<experiment>-<timestamp>")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(fn=cmd_run)
    sw = sub.add_parser("sweep", help="run (or resume) a parameter sweep from a TOML spec")
    sw.add_argument("spec")
    sw.add_argument("--out", default=None, help="default: runs/sweep-<name>")
    sw.add_argument("--chunk-rows", type=int, default=None,
                    help="rows (point x participant) per chunk; default from the memory budget")
    sw.add_argument("--quiet", action="store_true")
    sw.set_defaults(fn=cmd_sweep)
    rp = sub.add_parser("report", help="Supplementary Table 1: group comparisons")
    rp.add_argument("--participants", type=int, default=16, help="per group")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--out", default=None, help="default: runs/report-<timestamp>")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(fn=cmd_report)
    args = ap.parse_args(argv)
    try:
        args.fn(args)
    except ValueError as err:
        print(f"locad: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
