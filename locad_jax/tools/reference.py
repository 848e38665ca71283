"""Replay of the reference release's golden-data formats.

``replay_onestep`` computes single steps from a table of inputs (the
``onestep.csv`` format); ``replay_learning`` replays a whole adaptation run
with recorded noise (a ``learning/NAME/`` case directory). Both work on any
file in those formats.
"""

import json
import os
import re

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from ..model import constants as C
from ..model import controller, noise as noise_mod, schedule as sch, walker
from ..model.components import devices
from ..model.config import Config, resolve
from ..model.hooks import Observation
from ..model.params import Params, replace_params
from ..numerics import compiler
from ..population.simulation import simulate

ONESTEP_OUTPUTS = (
    "out_theta", "out_omega", "out_y", "out_S", "out_v_sw", "end_theta", "end_omega", "end_y",
    "t_end_of_stance", "t_midstance", "energy", "energy_rate", "step_time", "work_pushoff",
    "work_heelstrike", "first_half_time",
)
EXO_COLUMNS = ("exo_magnitude", "exo_half_width", "exo_start_angle", "exo_start_time")
NOISE_COLUMNS = ([f"explore_{i}" for i in range(1, 9)] + ["velocity_1", "velocity_2"]
                 + ["energy_mult", "energy_add", "context_1", "context_2"])


def reference_dir() -> str:
    """``$LOCAD_REFERENCE_DIR``, else ``../shared/reference`` from the working directory."""
    return os.environ.get("LOCAD_REFERENCE_DIR", os.path.join("..", "shared", "reference"))


def _knots(df: pd.DataFrame) -> np.ndarray:
    ids = sorted({int(m.group(1)) for c in df.columns if (m := re.fullmatch(r"knot(\d+)_t", c))})
    if not ids:
        raise ValueError("onestep table: no knot columns (knot1_t, knot1_v1, knot1_v2, ...)")
    cols = [[f"knot{i}_t", f"knot{i}_v1", f"knot{i}_v2"] for i in ids]
    return np.stack([df[c].to_numpy(np.float64) for c in cols], axis=1)  # (n, K, 3)


def _step_batch(state, nom, t0, odd, sched, exo, config):
    """One controlled step per row (no sensory noise), vmapped."""
    def one(s, n, t, sc, ex):
        v = sch.speed(sc, t, 0 if odd else 1)
        u = controller.controls(Observation(s, s[1], s[1] + v), n, jnp.asarray(C.GAINS))
        forces = (devices.exoskeleton.triangle(ex),) if config.devices else ()
        return walker.step(s, u, t, odd, walker.Environment(sc, forces), n[3], config)
    return compiler.jit(jax.vmap(one))(state, nom, t0, sched, exo)


def replay_onestep(csv_path) -> pd.DataFrame:
    """Compute every row of a one-step table (``onestep.csv`` format).

    Returns:
      DataFrame in the input's row order with ``case`` and ``kind`` (when
      present), the output columns of ``onestep.csv`` and ``fallen``;
      outputs of fallen rows are NaN.
    """
    df = pd.read_csv(csv_path)
    n = len(df)
    knots = _knots(df)
    exo_vals = (np.stack([df[c].to_numpy(np.float64) for c in EXO_COLUMNS], axis=1)
                if all(c in df for c in EXO_COLUMNS) else np.zeros((n, 4)))
    has_exo = exo_vals[:, 0] != 0
    exo_vals[~has_exo, 1] = 1.0   # unused; keep the triangle well defined
    state = df[["theta", "omega", "y", "S", "v_sw"]].to_numpy(np.float64)
    nom = df[["theta_end_n", "omega_n", "P_n", "y_n", "S_n"]].to_numpy(np.float64)
    idx = df["step_index"].to_numpy()
    out = pd.DataFrame(index=df.index, columns=list(ONESTEP_OUTPUTS), dtype=np.float64)
    fallen = np.zeros(n, dtype=bool)
    for odd in (True, False):
        for exo_on in (False, True):
            rows = np.flatnonzero(((idx % 2 == 1) == odd) & (has_exo == exo_on))
            if rows.size == 0:
                continue
            scheds = [sch.make_schedule(knots[r]) for r in rows]
            sched = sch.BeltSchedule(jnp.stack([s.t for s in scheds]), jnp.stack([s.v for s in scheds]))
            exo = devices.Exoskeleton(*(jnp.asarray(exo_vals[rows, j]) for j in range(4)))
            config = resolve(Config(devices=("exo",) if exo_on else ()), sched, Params(exo=exo))
            ns, o = _step_batch(jnp.asarray(state[rows]), jnp.asarray(nom[rows]),
                                jnp.asarray(df["t0"].to_numpy(np.float64)[rows]), odd, sched, exo,
                                config)
            ns = np.asarray(ns)
            vals = {
                "out_theta": ns[:, 0], "out_omega": ns[:, 1], "out_y": ns[:, 2], "out_S": ns[:, 3],
                "out_v_sw": ns[:, 4], "end_theta": o.theta_end, "end_omega": o.end_omega,
                "end_y": o.end_y, "t_end_of_stance": o.t_end_of_stance, "t_midstance": o.t_midstance,
                "energy": o.energy, "energy_rate": o.energy / o.step_time, "step_time": o.step_time,
                "work_pushoff": o.work_pushoff, "work_heelstrike": o.work_heelstrike,
                "first_half_time": o.first_half_time,
            }
            for k, v in vals.items():
                out.iloc[rows, out.columns.get_loc(k)] = np.asarray(v)
            fallen[rows] = np.asarray(o.fallen)
    out.loc[fallen, :] = np.nan
    out["fallen"] = fallen
    front = df[[c for c in ("case", "kind") if c in df]]
    return pd.concat([front, out], axis=1)


def load_case(case_dir):
    """``(params, schedule, config, noise)`` of a learning case directory."""
    with open(os.path.join(case_dir, "case.json")) as f:
        case = json.load(f)
    st = case.get("settings", {})
    names = {"energy_noise_mult": "energy_noise_mult", "energy_noise_add": "energy_noise_add",
             "velocity_noise": "velocity_noise", "learning_rate": "learning_rate",
             "memory_rate": "memory_rate", "memory_formation_rate": "memory_formation_rate",
             "lambda_energy": "lambda_energy", "nominal_energy": "nominal_energy",
             "exploration": "exploration", "gain_scaling": "gain_scaling"}
    unknown = set(st) - set(names)
    if unknown:
        raise ValueError(f"case.json settings: unknown setting {sorted(unknown)[0]!r}")
    exo = case.get("exo") or {}
    params = replace_params(Params(), **{names[k]: float(v) for k, v in st.items()},
                            **{f"exo.{k}": float(exo[k]) for k in devices.Exoskeleton._fields
                               if k in exo})
    schedule = sch.make_schedule(case["schedule"])
    n = int(case["n_strides"])
    config = resolve(Config(n_strides=n, devices=("exo",) if exo.get("magnitude") else ()),
                     schedule, params)
    z = pd.read_csv(os.path.join(case_dir, "noise.csv"))
    missing = [c for c in NOISE_COLUMNS if c not in z]
    if missing:
        raise ValueError(f"noise.csv: missing column {missing[0]!r}")
    if len(z) < n:
        raise ValueError(f"noise.csv: {len(z)} rows, fewer than n_strides={n}")
    noise = noise_mod.from_flat(jnp.asarray(z[NOISE_COLUMNS].to_numpy(np.float64)[:n]))
    return params, schedule, config, noise


def records_to_frame(rec: dict, strides) -> pd.DataFrame:
    """Per-stride records of one participant in the ``expected.csv`` layout."""
    cols = {"stride": np.asarray(strides) + 1, "t_start": rec["t_start"]}
    def put(name, arr):
        arr = np.asarray(arr)
        arr = arr.reshape(arr.shape[0], -1)
        for j in range(arr.shape[1]):
            cols[f"{name}_{j + 1}"] = arr[:, j]
    put("context", rec["context"])
    put("state", rec["state"])
    put("p_good", rec["p_good"])
    put("p_try", rec["p_try"])
    cols["J"] = np.asarray(rec["J"])
    cols["f_energy"] = np.asarray(rec["f_energy"])
    put("grad", rec["grad"])
    put("memory_M", np.swapaxes(np.asarray(rec["memory_M"]), 1, 2))  # column-major
    put("memory_e", rec["memory_e"])
    cols["memory_cos"] = np.asarray(rec["memory_cos"])
    put("theta_end", rec["theta_end"])
    put("step_time", rec["step_time"])
    put("step_energy", rec["step_energy"])
    cols["t_end"] = np.asarray(rec["t_end"])
    return pd.DataFrame(cols)


def replay_learning(case_dir) -> pd.DataFrame:
    """Replay a learning case (``case.json`` + ``noise.csv``) with its recorded noise.

    Returns:
      DataFrame with the columns of ``expected.csv``, one row per stride.
    """
    params, schedule, config, noise = load_case(case_dir)
    res = simulate(None, params, schedule, config, noise=noise)
    return records_to_frame(res.records, res.stride)
