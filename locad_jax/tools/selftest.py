"""``locad selftest``: does this machine compute the development machine's numbers?

Simulates a small fixed population of two experiments, the first 1,200 strides of
``classic-split-belt`` (baseline into the split) and the whole of ``exo-positive`` (a
device), 4 participants at seed 0, and compares a fingerprint of their tables (every
25th stride of :data:`COLUMNS`) with the one shipped in the package
(``selftest_fingerprint.json``), made on the development machine, whose CPU and JAX
versions it records. Prints ``bitwise identical``, or the largest difference per column
and both machines; exit status 0 or 1.

The fingerprint is regenerated, whenever the numerics change on purpose, by::

    python -m locad_jax.tools.selftest --write

Values are stored as ``float.hex`` strings (exact).
"""

import json
import os
import platform
import sys

import numpy as np

from .. import CPU_ISA_FLAG, CPU_LOOP_FLAG

#: (experiment, strides; None: the experiment's own).
CASES = (("classic-split-belt", 1200), ("exo-positive", None))
PARTICIPANTS = 4
SEED = 0
EVERY = 25
#: Table columns fingerprinted: the sensed cost, the gait and the learned controller.
COLUMNS = ("cost", "energy_rate", "step_length_odd", "step_length_even", "stride_period") + tuple(
    f"p_{j}" for j in range(1, 9))
FINGERPRINT = os.path.join(os.path.dirname(__file__), "selftest_fingerprint.json")


def machine() -> dict:
    """What the numbers may depend on: the CPU (model and vector extensions), JAX."""
    import jax
    import jaxlib

    from ..numerics.compiler import cpu_info

    cpu = {k: v for k, v in cpu_info().items() if k != "flags"}
    if "flags" in cpu_info():
        cpu["flags"] = " ".join(sorted(x for x in cpu_info()["flags"].split() if x.startswith(
            ("avx", "fma", "sse", "amx"))))
    if not cpu:
        cpu["model name"] = platform.processor() or platform.machine()
    return {"cpu": cpu, "machine": platform.machine(), "jax": jax.__version__,
            "jaxlib": jaxlib.__version__, "numpy": np.__version__}


def fingerprint() -> dict:
    """``{experiment: {column: (participants, samples) array}}`` computed here."""
    from ..workflows import experiments as ex, runner

    out = {}
    for name, strides in CASES:
        e = ex.get(name)
        df = runner.run(e, PARTICIPANTS, SEED, strides).table(e.protocol)
        df = df[df.stride % EVERY == 0]
        out[name] = {c: df.pivot(index="participant", columns="stride", values=c).to_numpy()
                     for c in COLUMNS}
    return out


def write(path: str = FINGERPRINT) -> None:
    """Compute the fingerprint here and write it (with this machine's description)."""
    from .. import __version__

    data = {"locad_jax": __version__, "machine": machine(), "participants": PARTICIPANTS,
            "seed": SEED, "every": EVERY,
            "cases": {name: {c: [[float(v).hex() for v in row] for row in a]
                             for c, a in cols.items()} for name, cols in fingerprint().items()}}
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=0)
    os.replace(tmp, path)


def load(path: str = FINGERPRINT) -> dict:
    """The shipped fingerprint: its description and ``{experiment: {column: array}}``."""
    with open(path) as f:
        data = json.load(f)
    data["cases"] = {name: {c: np.array([[float.fromhex(v) for v in row] for row in a])
                            for c, a in cols.items()} for name, cols in data["cases"].items()}
    return data


def differences(now: dict, ref: dict) -> list:
    """``[(experiment, column, largest |difference|, largest relative difference)]`` for
    each column that is not bitwise equal (NaN where both are NaN counts as equal)."""
    out = []
    for name, cols in ref.items():
        for c, b in cols.items():
            a = now[name][c]
            if a.shape == b.shape and np.array_equal(a, b, equal_nan=True):
                continue
            if a.shape != b.shape:
                out.append((name, c, np.inf, np.inf))
                continue
            d = np.abs(a - b)
            rel = d / np.maximum(np.abs(b), np.finfo(float).tiny)
            out.append((name, c, float(np.nanmax(d)), float(np.nanmax(rel))))
    return out


def not_covered(here: dict, ref: dict) -> str | None:
    """Why bitwise equality with the reference is not claimed for machine ``here``
    (None: it is: an x86-64 CPU with AVX2 and FMA, XLA's code limited to AVX2 and its
    loops compiled as the package's import sets them, the reference's JAX and jaxlib)."""
    flags = here["cpu"].get("flags", "").split()
    if here["machine"].lower() not in ("x86_64", "amd64"):
        return f"not an x86-64 CPU ({here['machine']})"
    if not {"avx2", "fma"} <= set(flags):
        return "a CPU without AVX2 and FMA"
    for flag, what in ((CPU_ISA_FLAG, "XLA's code is not limited to AVX2"),
                       (CPU_LOOP_FLAG, "XLA's loops are not compiled as the package sets")):
        if flag.lstrip("-") not in os.environ.get("XLA_FLAGS", ""):
            return (f"{what} (XLA_FLAGS lacks {flag}: JAX started before locad_jax was "
                    "imported, or LOCAD_JAX_NO_XLA_FLAGS is set)")
    if (here["jax"], here["jaxlib"]) != (ref["jax"], ref["jaxlib"]):
        return f"another JAX (the reference's: jax {ref['jax']}, jaxlib {ref['jaxlib']})"
    return None


def describe(m: dict) -> str:
    cpu = m["cpu"]
    return (f"{cpu.get('model name', '?')} (family {cpu.get('cpu family', '?')}, model "
            f"{cpu.get('model', '?')}; {cpu.get('flags', '?')}), jax {m['jax']}, "
            f"jaxlib {m['jaxlib']}")


def run(path: str = FINGERPRINT, stream=None) -> int:
    """The self-test: 0 when this machine computes the fingerprint bitwise, else 1."""
    stream = sys.stdout if stream is None else stream
    ref = load(path)
    cases = ", ".join(f"{n} {s or 'all'} strides" for n, s in CASES)
    print(f"locad selftest: {PARTICIPANTS} participants at seed {SEED} of {cases}", file=stream)
    print(f"  reference: {describe(ref['machine'])} (locad_jax {ref['locad_jax']})",
          file=stream)
    print(f"  this machine: {describe(machine())}", file=stream)
    diffs = differences(fingerprint(), ref["cases"])
    if not diffs:
        print("bitwise identical", file=stream)
        return 0
    for name, c, d, rel in diffs:
        print(f"  {name} {c}: largest difference {d:.3g} (relative {rel:.3g})", file=stream)
    print(f"differs from the reference in {len(diffs)} of "
          f"{sum(len(v) for v in ref['cases'].values())} columns", file=stream)
    why = not_covered(machine(), ref["machine"])
    print(f"  expected here: {why}" if why else "  unexpected: on this machine the numbers "
          "should be the reference's bits; please report it", file=stream)
    return 1


if __name__ == "__main__":
    import jax

    jax.config.update("jax_enable_x64", True)
    if sys.argv[1:] == ["--write"]:
        write()
        print(f"wrote {FINGERPRINT}")
    else:
        sys.exit(run())
