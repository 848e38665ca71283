"""Claims atlas: where each of the paper's directional claims holds over settings it leaves open.

``locad claims [--grid SPEC] --out DIR`` evaluates every claim of
:data:`CLAIMS` (the 14 comparisons of Supplementary Table 1,
:data:`locad_jax.analysis.report.ROWS`, and the phenomena claims of the
experiments, :data:`PHENOMENA`) at every point of a grid, and writes
``claims.csv`` (one row per claim and point) and one heat map per claim.

A grid spec is a sweep spec without ``experiment`` (``sweeps/claims/claims_coarse.toml``
is the default)::

    name = "claims-coarse"
    participants = 8          # per group and grid point
    seed = 0
    # strides = 400           # optional cap on every experiment's strides (tests)
    # claims = ["savings"]    # optional: only the claims whose name starts so
    [grid]
    learning_rate = [1.2e-4, 2.4e-4]
    "vary.learning_rate" = ["default", 0.5]   # log-normal CV; "default": the release's
    [vary]                    # optional, at every point
    exploration = "lognormal:0.2"

Each experiment a claim needs runs as one sweep over the grid
(:func:`locad_jax.workflows.sweep.run_sweep`: chunks of rows, ``DIR/sweeps/<experiment>/``,
resumed when interrupted); the spec of each is written next to it
(``DIR/sweeps/<experiment>.toml``). A claim's groups at a point are the
point's rows of its experiments' sweeps, with the same participant keys at
every point (common random numbers).
"""

import json
import math
import os
import re
import textwrap

import numpy as np
import pandas as pd

from locad_jax.workflows import experiments as ex
from locad_jax.workflows import sweep
from locad_jax.workflows import writing

from . import measures as am
from .report import ROWS, Measure, Row, SLA, table_s1

#: Keys of a grid spec.
GRID_KEYS = {"name", "description", "participants", "seed", "strides", "record_every",
             "memory_budget_mb", "grid", "point", "vary", "claims"}
#: A grid value of ``vary.NAME`` that leaves the experiment's own variation (the release's).
DEFAULT = "default"


def _zero(exp, phase):
    return Measure(exp, "zero (one-sample test)",
                   lambda df: np.zeros(df["participant"].nunique()), phase)


def _m(exp, label, fn, phase, unit="non-dim"):
    return Measure(exp, label, fn, phase, unit)


def _early(phase, n=30):
    return lambda df: np.nanmean(am.phase_matrix(df, phase, SLA)[0][:, :n], axis=1)


#: Phenomena claims of the experiments (as tests/test_phenomena.py measures them), as
#: rows of the same form as Table S1's: one-sample claims test against zero (paired).
PHENOMENA = [
    Row("classic split belt: positive late asymmetry (final SLA > 0)", "Fig. 3 / 4",
        _m("classic-split-belt", "final SLA in adaptation",
           lambda df: am.plateau(am.phase_matrix(df, "adaptation", SLA)[0]), "adaptation"),
        _zero("classic-split-belt", "adaptation"), True, "greater", "a > b"),
    Row("classic split belt: de-adaptation faster than adaptation", "Fig. 3",
        _m("classic-split-belt", "time constant in post-adaptation",
           lambda df: am.time_constant(am.phase_matrix(df, "post-adaptation", SLA)[0], skip=10),
           "post-adaptation", "strides"),
        _m("classic-split-belt", "time constant in adaptation",
           lambda df: am.time_constant(am.phase_matrix(df, "adaptation", SLA)[0], skip=10),
           "adaptation", "strides"), True, "less", "a < b"),
    Row("classic split belt: positive after-effect", "Fig. 3",
        _m("classic-split-belt", "after-effect (SLA, first 8 strides tied)",
           lambda df: am.after_effect(am.phase_matrix(df, "post-adaptation", SLA)[0],
                                      am.phase_matrix(df, "baseline", SLA)[0]),
           "post-adaptation"),
        _zero("classic-split-belt", "post-adaptation"), True, "greater", "a > b"),
    Row("savings: SLA over the first 30 strides of re-adaptation above the first adaptation's",
        "Fig. 5", _m("savings", "mean SLA, first 30 strides of adaptation 2",
                     _early("adaptation 2"), "adaptation 2"),
        _m("savings", "mean SLA, first 30 strides of adaptation 1", _early("adaptation 1"),
           "adaptation 1"), True, "greater", "a > b"),
]

#: Every claim of the atlas: Table S1's 14, then the phenomena.
CLAIMS = list(ROWS) + PHENOMENA
CSV_COLUMNS = ["claim", "figure", "paper_direction", "found_direction", "p_value", "agrees",
               "mean_a", "mean_b", "n_a", "n_b"]


def grid_path(name: str) -> str:
    """Path of a grid spec: a file, or a shipped grid by name (``claims-coarse``:
    ``sweeps/claims/claims_coarse.toml``; shipped grids are apart from the sweeps,
    which are specs of one experiment)."""
    import importlib.resources

    if os.path.isfile(name) or name.endswith(".toml"):
        return name
    folder = importlib.resources.files("locad_jax.sweeps") / "claims"
    f = folder / (name.replace("-", "_") + ".toml")
    if not f.is_file():
        known = sorted(x.name[:-5].replace("_", "-") for x in folder.iterdir()
                       if x.name.endswith(".toml"))
        raise ValueError(f"unknown claims grid {name!r}: not a file, and the shipped grids are "
                         f"{', '.join(known)}")
    return str(f)


def load_grid(path) -> dict:
    """Read and check a grid spec (ValueError naming the file and the key)."""
    spec = ex.read_toml(path)
    unknown = set(spec) - GRID_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key {sorted(unknown)[0]!r}; known: {sorted(GRID_KEYS)}")
    if ("grid" in spec) == ("point" in spec):
        raise ValueError(f"{path}: give exactly one of [grid] or [[point]]")
    pats = spec.get("claims", [])
    if not isinstance(pats, list) or not all(isinstance(p, str) for p in pats):
        raise ValueError(f"{path}: claims: a list of claim-name prefixes")
    for p in pats:
        if not any(c.comparison.startswith(p) for c in CLAIMS):
            raise ValueError(f"{path}: claims: no claim starts with {p!r}; claims: "
                             + "; ".join(c.comparison for c in CLAIMS))
    tables = [spec["grid"]] if "grid" in spec else spec["point"]
    for t in tables:
        for k in t:
            if k.startswith(sweep.VARY):
                from locad_jax.workflows.variability import check_name

                try:
                    check_name(k[len(sweep.VARY):], "grid parameter")
                except ValueError as err:
                    raise ValueError(f"{path}: {err}") from None
            elif k not in sweep.SWEEPABLE:
                raise ValueError(f"{path}: unknown grid parameter {k!r}; known: "
                                 f"{', '.join(sweep.SWEEPABLE)} and vary.NAME")
    return spec


def select(spec) -> list:
    """The claims a grid spec asks for (all by default)."""
    pats = spec.get("claims", [])
    return [c for c in CLAIMS if not pats or any(c.comparison.startswith(p) for p in pats)]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf" if v < 0 else "nan")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {v!r} to TOML")


def _toml(spec: dict) -> str:
    """A sweep spec as TOML (scalars, lists, [grid], [vary] tables, [[point]] lists)."""
    lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in spec.items()
             if not isinstance(v, dict) and k != "point"]
    for k, v in spec.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in v.items()]
    for p in spec.get("point", []):
        lines += ["", "[[point]]"] + [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in p.items()]
    return "\n".join(lines) + "\n"


def _drop_defaults(points):
    """Grid points without their ``vary.NAME = "default"`` entries (the experiment's own)."""
    return [{k: v for k, v in p.items() if not (k.startswith(sweep.VARY) and v == DEFAULT)}
            for p in points]


def sweep_specs(spec, claims, participants=None, strides=None) -> dict:
    """``{experiment: (sweep spec dict, grid points)}`` of the experiments the claims
    need, in the order they run: the claims' groups, cheapest claim (fewest strides)
    first, so that an interrupted atlas has whole claims done."""
    def cost(c):
        return sum(ex.get(n).n_strides for n in {c.a.experiment, c.b.experiment})

    names = list(dict.fromkeys(n for c in sorted(claims, key=cost)
                               for n in (c.a.experiment, c.b.experiment)))
    if "grid" in spec:
        import itertools

        keys = list(spec["grid"])
        lists = [v if isinstance(v, list) else [v] for v in spec["grid"].values()]
        points = [dict(zip(keys, combo)) for combo in itertools.product(*lists)]
    else:
        points = [dict(p) for p in spec["point"]]
    out = {}
    for name in names:
        n = ex.get(name).n_strides
        cap = strides if strides is not None else spec.get("strides")
        s = {"experiment": name, "participants": participants or spec.get("participants", 8),
             "seed": spec.get("seed", 0), "record_every": spec.get("record_every", 1)}
        if cap is not None:
            s["strides"] = int(min(int(cap), n))
        if "memory_budget_mb" in spec:
            s["memory_budget_mb"] = spec["memory_budget_mb"]
        if spec.get("vary"):
            s["vary"] = dict(spec["vary"])
        s["point"] = _drop_defaults(points)
        out[name] = (s, points)
    return out


def _evaluate(claim, tables):
    """One claim's row (CSV_COLUMNS but claim) on tables of one grid point."""
    try:
        t, _ = table_s1(tables, [claim])
        r = t.iloc[0]
        return {"found_direction": r.found_direction, "p_value": r.p_value, "agrees": r.agrees,
                "mean_a": r.mean_a, "mean_b": r.mean_b, "n_a": r.n_a, "n_b": r.n_b}
    except (ValueError, KeyError) as err:   # a phase not reached (short runs), no data
        return {"found_direction": "insufficient data", "p_value": float("nan"),
                "agrees": False, "mean_a": float("nan"), "mean_b": float("nan"), "n_a": 0,
                "n_b": 0, "error": str(err)}


def run_claims(grid_path, out: str, participants: int | None = None,
               strides: int | None = None, progress: bool = False, chunk_rows=None,
               done_only: bool = False, **sweep_options) -> pd.DataFrame:
    """Run (or resume) the atlas; writes ``claims.csv``, ``claims.md`` and heat maps.

    Args:
      grid_path: grid spec (TOML).
      out: output folder.
      participants: per group and point (default: the spec's).
      strides: cap on every experiment's strides (default: the spec's, else the
        experiments' own). Claims whose phases are not reached are
        "insufficient data".
      chunk_rows, sweep_options: passed to :func:`locad_jax.workflows.sweep.run_sweep`.
      done_only: simulate nothing; evaluate only the claims whose experiments'
        sweeps in ``out`` are complete (an atlas still running or interrupted).

    Returns:
      ``(claims table, heat-map paths)``.
    """
    spec = load_grid(grid_path)
    claims = select(spec)
    specs = sweep_specs(spec, claims, participants, strides)
    if done_only:
        done = {n for n in specs if _complete(os.path.join(out, "sweeps", n), specs[n][0])}
        claims = [c for c in claims if {c.a.experiment, c.b.experiment} <= done]
        if not claims:
            raise ValueError(f"{out}: no claim has all its sweeps complete yet")
        specs = {n: v for n, v in specs.items() if n in done}
    os.makedirs(os.path.join(out, "sweeps"), exist_ok=True)
    grid_points = next(iter(specs.values()))[1]
    grid_cols = list(dict.fromkeys(k for p in grid_points for k in p))
    data = {}
    for name, (s, _) in specs.items():
        path = os.path.join(out, "sweeps", f"{name}.toml")
        writing.write_text(_toml(s), path)
        sweep.run_sweep(path, os.path.join(out, "sweeps", name), progress=progress,
                        chunk_rows=chunk_rows, **sweep_options)
        data[name] = sweep.load(os.path.join(out, "sweeps", name))
    recs = []
    for g, point in enumerate(grid_points):
        tables = {n: df[df["point"] == g].reset_index(drop=True) for n, df in data.items()}
        for c in claims:
            row = {"claim": c.comparison, **{k: point.get(k, _missing(k)) for k in grid_cols},
                   "figure": c.figure, "paper_direction": c.paper_direction,
                   **_evaluate(c, tables)}
            recs.append(row)
    cols = ["claim"] + grid_cols + CSV_COLUMNS[1:]
    table = pd.DataFrame(recs)
    table = table[cols + [c for c in table.columns if c not in cols]]
    writing.write_csv(table, os.path.join(out, "claims.csv"))
    figs = heat_maps(table, grid_cols, out)
    writing.write_text(markdown(table, grid_cols, spec, specs, grid_path), os.path.join(out,
                                                                                      "claims.md"))
    return table, figs


def _complete(folder, spec) -> bool:
    """Whether the sweep in ``folder`` has every chunk written (and is of this spec)."""
    man = os.path.join(folder, "manifest.json")
    if not os.path.exists(man):
        return False
    with open(man) as f:
        m = json.load(f)
    return (len(m.get("chunks", {})) == m.get("n_chunks", -1)
            and m.get("participants") == spec["participants"]
            and len(m.get("points", [])) == len(spec["point"]))


def _missing(k):
    return DEFAULT if k.startswith(sweep.VARY) else float("nan")


def slug(name: str) -> str:
    """File-name form of a claim (``claim-savings-re-adaptation-faster``)."""
    return "claim-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")[:60]


def _label(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


def _order(vals):
    u = list(dict.fromkeys(vals))
    try:
        return sorted(u, key=lambda v: (0, float(v)) if not isinstance(v, str) else (1, v))
    except (TypeError, ValueError):
        return u


def heat_maps(table: pd.DataFrame, grid_cols, out: str) -> list:
    """One figure per claim: agreement with the paper over the grid.

    The first two grid parameters are the axes (one: a single row); further
    ones are facets (one panel per combination). Cells: green agrees, red
    differs (found direction written), grey insufficient data; the p-value
    in each cell.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["#d9534f", "#5cb85c", "#bbbbbb"])
    xcol = grid_cols[0] if grid_cols else None
    ycol = grid_cols[1] if len(grid_cols) > 1 else None
    facets = grid_cols[2:]
    paths = []
    short = {"a < b": "a<b", "a > b": "a>b", "no significant difference": "n.s.",
             "insufficient data": "n/a"}
    for claim, t in table.groupby("claim", sort=False):
        fkeys = (list(dict.fromkeys(map(tuple, t[facets].astype(object).values.tolist())))
                 if facets else [()])
        fig, axes = plt.subplots(1, len(fkeys), figsize=(3.2 * len(fkeys) + 0.6, 3.3),
                                 squeeze=False)
        xs = _order(t[xcol]) if xcol else [None]
        ys = _order(t[ycol]) if ycol else [None]
        for ax, fk in zip(axes.flat, fkeys):
            sub = t
            for k, v in zip(facets, fk):
                sub = sub[sub[k].astype(object) == v]
            z = np.full((len(ys), len(xs)), np.nan)
            for _, r in sub.iterrows():
                i = ys.index(r[ycol]) if ycol else 0
                j = xs.index(r[xcol]) if xcol else 0
                z[i, j] = 2 if r.found_direction == "insufficient data" else float(r.agrees)
                ax.text(j, i, f"{short.get(r.found_direction, r.found_direction)}\n"
                        f"p={r.p_value:.2g}", ha="center", va="center", fontsize=7)
            ax.imshow(z, cmap=cmap, vmin=0, vmax=2, origin="lower", aspect="auto")
            ax.set_xticks(range(len(xs)), [_label(v) for v in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [_label(v) for v in ys], fontsize=7)
            ax.set_xlabel(xcol or "", fontsize=8)
            ax.set_ylabel(ycol or "", fontsize=8)
            if facets:
                ax.set_title(", ".join(f"{k}={_label(v)}" for k, v in zip(facets, fk)), fontsize=7)
        r0 = t.iloc[0]
        width = int(14 * (3.2 * len(fkeys) + 0.6))
        fig.suptitle(textwrap.fill(f"{claim} ({r0.figure})", width) + f"\npaper: "
                     f"{r0.paper_direction}; green agrees, red differs, grey no data", fontsize=8)
        fig.tight_layout()
        path = os.path.join(out, slug(claim) + ".png")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def summary(table: pd.DataFrame, grid_cols) -> dict:
    """Claims by where they agree with the paper: ``everywhere``, ``in part``,
    ``nowhere`` (over the points with data), ``no data``; and ``s1_per_point``, the
    number of Table S1 directions agreeing at each grid point (of ``s1_total``)."""
    t = table.assign(data=table.found_direction != "insufficient data")
    by = t.groupby("claim", sort=False).agg(agree=("agrees", "sum"), n=("data", "sum"))
    out = {"everywhere": [c for c, r in by.iterrows() if r.n > 0 and r.agree == r.n],
           "in part": [c for c, r in by.iterrows() if 0 < r.agree < r.n],
           "nowhere": [c for c, r in by.iterrows() if r.n > 0 and r.agree == 0],
           "no data": [c for c, r in by.iterrows() if r.n == 0]}
    s1 = table[table.claim.isin([r.comparison for r in ROWS])]
    if len(s1):
        per = s1.groupby(grid_cols, sort=False, dropna=False).agrees.sum() if grid_cols else \
            pd.Series([s1.agrees.sum()])
        out["s1_per_point"] = per
        out["s1_total"] = int(s1.claim.nunique())
    return out


def markdown(table, grid_cols, spec, specs, grid_path) -> str:
    s = summary(table, grid_cols)
    first = next(iter(specs.values()))[0]
    lines = ["# Claims atlas", "",
             f"Grid `{os.path.basename(str(grid_path))}`: " + ", ".join(
                 f"{k} in {sorted(set(map(_label, table[k])))}" for k in grid_cols)
             + f"; {first['participants']} participants per group and point, seed "
               f"{first['seed']}" + (f", [vary] {spec['vary']}" if spec.get("vary") else "")
             + ". A `vary.NAME` number is a log-normal CV (mean at the nominal value), "
               "`default` the experiment's own variation (the release's 25% learning-rate "
               "spread in the interference groups).", ""]
    for k in ("everywhere", "in part", "nowhere", "no data"):
        if k == "no data" and not s[k]:
            continue
        lines.append(f"**Agrees with the paper {k}** ({len(s[k])}): "
                     + ("; ".join(s[k]) if s[k] else "none") + ".")
        lines.append("")
    if "s1_per_point" in s:
        per = s["s1_per_point"]
        lines.append(f"Table S1 directions agreeing per point (of {s['s1_total']}): "
                     + "; ".join(f"{dict(zip(grid_cols, k if isinstance(k, tuple) else (k,)))}: "
                                 f"{int(v)}" for k, v in per.items()) + ".")
        lines.append("")
    lines += ["| claim | " + " | ".join(grid_cols) + " | found | p | agrees |",
              "|---|" + "---|" * len(grid_cols) + "---|---|---|"]
    for _, r in table.iterrows():
        lines.append(f"| {r.claim} | " + " | ".join(_label(r[k]) for k in grid_cols)
                     + f" | {r.found_direction} | {r.p_value:.3g} | {'yes' if r.agrees else 'no'} |")
    return "\n".join(lines) + "\n"


__all__ = ["CLAIMS", "PHENOMENA", "heat_maps", "load_grid", "run_claims", "summary"]
