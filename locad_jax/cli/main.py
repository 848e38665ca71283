"""The ``locad`` command's parser: it parses the command line and dispatches to
:mod:`locad_jax.cli.commands`."""

import argparse
import os
import sys

from .. import __version__
from . import commands
from .arguments import DEFAULT_PARTICIPANTS


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows defaults, except None ones (those say in their help what they default to)."""

    def _get_help_string(self, action):
        return action.help if action.default is None else super()._get_help_string(action)


VARY_HELP = ("draw a parameter per participant (repeatable): lognormal:CV (mean at the "
             "nominal value), normal:SD or normal:PCT%% (unbounded parameters only), "
             "truncnormal:SD[:LO:HI] (truncated to the parameter's range), uniform:LO:HI, "
             "or none; e.g. learning_rate=lognormal:0.25 (replaces the release's learning-rate "
             "spread); recorded as a column named after the parameter")


def cluster_options(p) -> None:
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks as tasks on the Dask "
                   "cluster of this scheduler (e.g. tcp://10.0.0.5:8786); --out must be a "
                   "folder every worker can write (pip install 'locad_jax[cluster]')")
    p.add_argument("--workers", type=int, metavar="N", help="run the chunks on a local Dask "
                   "cluster of N worker processes (one thread each)")


def population_options(p, size: str, sweep: bool = False) -> None:
    """``--participants``, ``--seed``, ``--strides`` (a sweep's default to its spec's),
    and ``--max-memory`` for a run."""
    spec = "the spec's, else " if sweep else ""
    p.add_argument("--participants", type=int,
                   help=f"{size} (default: {spec}{DEFAULT_PARTICIPANTS})")
    p.add_argument("--seed", type=int, help=f"seed of the participants' noise, 0 to 2^63 - 1 "
                                            f"(default: {spec}0)")
    p.add_argument("--strides", type=int, help=f"strides to simulate (default: {spec}the "
                                               "experiment's)")
    if not sweep:
        p.add_argument("--max-memory", metavar="SIZE", help="refuse to start a run estimated "
                       "to need more memory than SIZE (e.g. 8GB; default: 90%% of the memory "
                       "this machine has available)")


#: Where the formats are described, in every installed copy (`locad docs PAGE`).
FORMATS = ("file formats: `locad docs experiments` (TOML experiments), `locad docs sweeps` "
           "(sweep specs), `locad docs columns` (the table's columns)")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="locad", formatter_class=_Help,
                                 description="LocAd locomotor adaptation simulator")
    ap.add_argument("--version", action="version", version=f"locad_jax {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    jax_opts = argparse.ArgumentParser(add_help=False)
    jax_opts.add_argument("--no-compile-cache", action="store_true",
                          help="do not use the caches of compiled programs (JAX's persistent "
                               "compilation cache and the model's programs; also: "
                               "LOCAD_NO_COMPILE_CACHE=1)")
    jax_opts.add_argument("--quiet", action="store_true", help="no progress bar")
    jax_opts.add_argument("--devices", type=int, metavar="N",
                          help="split each population over N CPU devices, one per core to "
                               "use (default: one per core for run and sweep, else 1; the "
                               "numbers are the same, bitwise)")

    def command(name, fn, help, **kw):
        p = sub.add_parser(name, help=help, description=help, formatter_class=_Help, **kw)
        p.set_defaults(fn=fn)
        return p

    command("experiments", commands.cmd_experiments, "list the experiments")
    command("params", commands.cmd_params, "list the parameters (--set NAME=VALUE, sweeps): "
            "defaults, ranges, shapes, units")
    d = command("docs", commands.cmd_docs, "print a reference page: the file formats, the "
                "table's columns, the theories (the same text as the project's documentation)")
    d.add_argument("page", choices=commands.DOC_PAGES, help="the page")
    command("selftest", commands.cmd_selftest, "check that this machine computes the "
            "development machine's numbers: a small fixed population of two experiments "
            "against the fingerprint shipped in the package; exit 0 when bitwise identical, "
            "else 1 with the largest difference per column", parents=[jax_opts])
    command("components", commands.cmd_components, "list the model's components by slot "
            "(select one with --with NAME or an experiment's [config])")
    r = command("run", commands.cmd_run, "simulate an experiment for a population",
                parents=[jax_opts], epilog=FORMATS)
    r.set_defaults(every_core=True)
    r.add_argument("experiment", nargs="?", help="a name or release alias (see `locad "
                   "experiments`) or a .toml file")
    r.add_argument("--from", dest="from_run", metavar="RUN.json",
                   help="rerun the run recorded in a run.json from its experiment_spec, "
                        "overrides, seed, participants and strides (the same table, bitwise); "
                        "its other fields record what ran, and an edit to them is an error")
    population_options(r, "population size")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (e.g. learning_rate=2e-4); repeatable; the "
                        "settable NAMEs, with defaults and ranges, are listed by `locad params`")
    r.add_argument("--with", dest="with_components", action="append", metavar="NAME",
                   help="select a component (a device, the metronome, the explicit module, "
                        "another objective...; `locad components` lists them) in its slot; "
                        "repeatable; its parameters are then settable with --set")
    r.add_argument("--out", help="output folder (default: runs/<experiment>-<timestamp>)")
    r.add_argument("--vary", action="append", metavar="NAME=DIST", help=VARY_HELP)
    sw = command("sweep", commands.cmd_sweep, "run (or resume) a parameter sweep from a TOML spec",
                 parents=[jax_opts], epilog=FORMATS)
    sw.set_defaults(every_core=True)
    sw.add_argument("spec", help="a shipped sweep by name (feedback-gains, learning-rate, "
                    "memory-rate, sensory-noise) or a TOML spec file")
    population_options(sw, "participants per point", sweep=True)
    sw.add_argument("--out", help="output folder (default: runs/sweep-<name>)")
    sw.add_argument("--chunk-rows", type=int, help="rows (point x participant) per chunk "
                    "(default: from the spec's memory budget); the numbers do not depend on it")
    sw.add_argument("--vary", action="append", metavar="NAME=DIST",
                    help=VARY_HELP.replace("(repeatable)", "at every point, added to the spec's "
                                           "[vary] (repeatable)"))
    cluster_options(sw)
    rp = command("report", commands.cmd_report, "Supplementary Table 1: group comparisons",
                 parents=[jax_opts])
    rp.add_argument("--participants", type=int, default=16, help="participants per group")
    rp.add_argument("--seed", type=int, default=0, help="seed of the participants' noise")
    rp.add_argument("--out", help="output folder (default: runs/report-<timestamp>)")
    rp.add_argument("--vary", action="append", metavar="NAME=DIST",
                    help=VARY_HELP.replace("(repeatable)", "in every group (repeatable)"))
    cl = command("claims", commands.cmd_claims, "claims atlas: every Table S1 and phenomena claim over "
                 "a grid of settings (claims.csv, a heat map per claim)", parents=[jax_opts])
    cl.add_argument("--grid", default="claims-coarse", help="a grid spec (TOML) or a shipped "
                    "one by name (claims-coarse: 8 points, 8 participants)")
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
    cluster_options(cl)
    cp = command("compare", commands.cmd_compare, "run one protocol under each theory (energy, "
                 "symmetry, ...): compare.csv and one figure", parents=[jax_opts])
    cp.add_argument("experiment", help="a name or release alias (see `locad experiments`) or "
                    "a .toml file")
    population_options(cp, "population size per theory")
    cp.add_argument("--theories", metavar="A,B", help="comma-separated theory names (default: "
                    "all registered; `locad docs theories` lists them)")
    cp.add_argument("--out", help="output folder (default: runs/compare-<experiment>-"
                                  "<timestamp>)")
    ft = command("fit", commands.cmd_fit, "fit parameters to observed step length asymmetry "
                 "curves, per participant and for the group: fit.json, fits.csv, fit.png",
                 parents=[jax_opts])
    ft.add_argument("observed", metavar="OBSERVED.csv", help="columns participant, "
                    "step_length_asymmetry (or per-leg step lengths in metres: "
                    "step_length_fast and step_length_slow, or step_length_left and "
                    "step_length_right with --fast-leg) and each row's stride: stride "
                    "(0-based), or phase and phase_stride (0 its first, -1 its last), or "
                    "time_s (seconds from the protocol's start); other columns are ignored, "
                    "empty values skipped")
    ft.add_argument("--experiment", help="the protocol and settings the participants "
                    "walked: a name or alias (see `locad experiments`) or a .toml file "
                    "(or --condition)")
    ft.add_argument("--condition", action="append", metavar="LABEL=EXPERIMENT",
                    help="several conditions fitted jointly (repeatable): rows whose column "
                    "condition is LABEL walked EXPERIMENT (for example three speed "
                    "differences, each its own protocol)")
    ft.add_argument("--per-condition", action="append", metavar="NAME", help="with "
                    "--condition: fit NAME separately per condition (reported NAME@LABEL); "
                    "the other parameters are shared across a participant's conditions")
    ft.add_argument("--format", choices=("long", "wide"), default="long",
                    help="long: a row per observed stride; wide: a row per participant with "
                    "columns stride0, stride1, ... (blank-padded), as published datasets")
    ft.add_argument("--id-column", metavar="NAME", help="wide tables: the participant's "
                    "column")
    ft.add_argument("--count-column", metavar="NAME", help="wide tables: a column with each "
                    "row's number of strides (later stride columns are ignored)")
    ft.add_argument("--fast-leg", choices=("left", "right"), help="step_length_left/_right "
                    "tables: the leg on the faster belt (or a column fast_leg per row)")
    ft.add_argument("--target", choices=("step_length_asymmetry", "step_lengths", "energy"),
                    default="step_length_asymmetry", help="what is fitted: the step length "
                    "asymmetry, or the fast and slow step lengths in metres (the model's "
                    "through the protocol's leg length; needs per-leg lengths), or the energy "
                    "alone (OBSERVED is then an energy table, as --energy)")
    ft.add_argument("--energy", metavar="ENERGY.csv", help="an energy time course fitted "
                    "jointly: columns participant, time_s (or stride, or phase and "
                    "phase_stride) and energy_percent_change (from --energy-onset) or "
                    "energy_rate (the model's units); against the model's rate through its "
                    "calorimetry lag")
    ft.add_argument("--energy-onset", metavar="PHASE", help="the phase whose first stride "
                    "energy_percent_change is relative to")
    ft.add_argument("--energy-weight", type=float, default=1.0, metavar="W", help="the "
                    "energy's weight in the loss (step-length channels: 1)")
    ft.add_argument("--fit", default="learning_rate", metavar="NAME[,NAME...]",
                    help="scalar parameters to fit (see `locad params`)")
    ft.add_argument("--theories", metavar="NAME[,NAME...]", help="which theory explains the "
                    "data: fit each theory's own free parameters (see `locad docs theories`) "
                    "with leave-one-participant-out fits and write theories.csv (in-sample "
                    "and held-out error, likelihood, AIC, BIC, a paired test against the "
                    "best), theories.png and theories.json; --fit is then not used")
    ft.add_argument("--strides", type=int, help="strides simulated (default: up to the last "
                    "observed stride)")
    ft.add_argument("--seed", type=int, default=0, help="seed of the model participants' "
                    "noise (common random numbers)")
    ft.add_argument("--participants-model", type=int, default=8, metavar="K",
                    help="simulated participants averaged into the model curve")
    ft.add_argument("--starts", type=int, default=3, help="starting points of the group fit: "
                    "the experiment's value (or --start) and points spanning the parameter's "
                    "range (or --bounds; else a factor 10 either side)")
    ft.add_argument("--participant-starts", type=int, default=1, metavar="N",
                    help="starting points of each participant's fit (gradient): the first N "
                    "of the group's; the lowest loss kept")
    ft.add_argument("--start", action="append", metavar="NAME=VALUE", help="start the fit of "
                    "NAME at VALUE instead of the experiment's value (repeatable)")
    ft.add_argument("--bounds", action="append", metavar="NAME=LO:HI", help="fit NAME inside "
                    "[LO, HI] (within its range; repeatable)")
    ft.add_argument("--iterations", type=int, default=40, help="Adam iterations (gradient) or "
                    "generations (cmaes)")
    ft.add_argument("--method", choices=("gradient", "cmaes", "grid"), default="gradient",
                    help="the optimiser: gradient (Adam, forward-mode gradients), cmaes "
                    "(CMA-ES, each generation one batch) or grid (--grid cells per parameter "
                    "over --bounds, each cell simulated once for every participant)")
    ft.add_argument("--grid", type=int, default=20, metavar="N", help="grid method: cells per "
                    "parameter")
    ft.add_argument("--out", help="output folder (default: runs/fit-<experiment>-<timestamp>)")
    return ap


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(argv)
    args.argv = argv
    try:
        status = args.fn(args)
    except BrokenPipeError:   # output piped into a command that stopped reading (head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ValueError, OSError) as err:
        print(f"locad: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"locad: interrupted: {str(err) or 'files already written are complete'}",
              file=sys.stderr)
        return 130
    return status or 0
