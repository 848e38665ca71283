"""The benchmark beside the user path: ``python -m locad_jax.bench``.

One after the other, each in a fresh process (a process's device count is fixed
when JAX starts), on the classic split belt with ``--participants`` (default
1,024) participants and ``--strides`` strides:

* ``simulate_population``: the benchmark (:mod:`locad_jax.tools.bench`), one device
  and one per core: compile time and best-of-``--repeats`` run time;
* ``locad run classic-split-belt``: with ``--devices 1``, the default (twice: with an
  empty persistent compilation cache, then with the cache it filled: what a user's
  next run costs) and ``--devices 2``; end to end (process start, compilation,
  simulation, table, files);
* ``locad sweep``: 4 learning rates x ``participants / 4`` participants (the same rows),
  end to end, on the default devices.

Prints each one's wall time, its participant-strides per second (participants x
strides over the wall time; over the run time alone: for the benchmark its best
timed run, for ``locad run`` the simulation as ``run.json`` records it, compilation
included) and the process's peak resident memory; ``--json`` ends with the rows as a
JSON list.

    python -m locad_jax.bench [--participants 1024] [--strides 3950] [--repeats 2] [--json]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from .numerics.compiler import core_count

SWEEP = """name = "bench"
description = "the benchmark's sweep: classic split belt at four learning rates"
experiment = "classic-split-belt"
participants = {participants}
seed = 0

[grid]
learning_rate = [4e-5, 8e-5, 1.2e-4, 2.4e-4]
"""


def _child(argv: list, env: dict | None = None) -> tuple:
    """Run ``python argv`` to completion (environment: ours less a JAX cache folder, with
    ``env``): ``(wall s, peak resident MB, stdout)``."""
    t0 = time.perf_counter()
    base = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}  # ours only
    proc = subprocess.Popen([sys.executable, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**base, **(env or {})})
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n{err[-2000:]}")
    return wall, _peak_mb(out, err), out


def _peak_mb(out: str, err: str) -> float | None:
    for line in reversed((out + err).splitlines()):
        if line.startswith("PEAK_MB "):
            return float(line.split()[1])
    return None


#: Prefix that makes a child print its peak resident memory when it exits.
_PEAK = ("import atexit, resource, runpy, sys; atexit.register(lambda: print('PEAK_MB', "
         "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, file=sys.stderr)); ")


def _module(name: str, args: list) -> list:
    return ["-c", _PEAK + f"sys.argv = [{name!r}] + {args!r}; "
            f"runpy.run_module({name!r}, run_name='__main__')"]


def measure(participants: int, strides: int, repeats: int) -> list:
    """The rows: one per path, measured one after the other."""
    rows, cores = [], core_count()
    base = ["--participants", str(participants), "--strides", str(strides)]
    for devices in sorted({1, cores}):
        wall, peak, out = _child(_module("locad_jax.tools.bench", [
            "--sizes", str(participants), "--strides", str(strides), "--repeats", str(repeats),
            "--devices", str(devices), "--json"]))
        r = json.loads(out.strip().splitlines()[-1])[0]
        rows.append({"path": "simulate_population", "devices": devices, "wall_s": wall,
                     "compile_s": r["compile_s"], "run_s": r["run_s"], "peak_mb": peak,
                     "participants": participants})
    with tempfile.TemporaryDirectory() as tmp:
        # a cache of its own, used even where LOCAD_NO_COMPILE_CACHE is set (the tests')
        cache = {"XDG_CACHE_HOME": os.path.join(tmp, "cache"), "LOCAD_NO_COMPILE_CACHE": "0"}
        for devices, use in ((1, "none"), (None, "empty"), (None, "warm"), (2, "none")):
            flag = ([] if devices is None else ["--devices", str(devices)]) + (
                ["--no-compile-cache"] if use == "none" else [])
            out = os.path.join(tmp, f"run{len(rows)}")
            wall, peak, _ = _child(_module("locad_jax.cli", [
                "run", "classic-split-belt", *base, "--quiet", "--out", out, *flag]), cache)
            with open(os.path.join(out, "run.json")) as f:
                run_s = json.load(f)["wall_s"]
            rows.append({"path": "locad run", "devices": devices or cores, "default": devices is None,
                         "cache": use,
                         "wall_s": wall, "run_s": run_s, "peak_mb": peak,
                         "participants": participants})
        spec = os.path.join(tmp, "bench.toml")
        with open(spec, "w") as f:
            f.write(SWEEP.format(participants=participants // 4))
        wall, peak, _ = _child(_module("locad_jax.cli", [
            "sweep", spec, "--strides", str(strides), "--quiet", "--no-compile-cache",
            "--out", os.path.join(tmp, "sweep")]))
        rows.append({"path": "locad sweep", "devices": cores, "default": True, "wall_s": wall,
                     "peak_mb": peak, "participants": 4 * (participants // 4)})
    for r in rows:
        n = r["participants"] * strides
        r["strides"] = strides
        r["participant_strides_per_s"] = n / r["wall_s"]
        if "run_s" in r:
            r["run_participant_strides_per_s"] = n / r["run_s"]
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=1024)
    ap.add_argument("--strides", type=int, default=3950)
    ap.add_argument("--repeats", type=int, default=2,
                    help="timed runs of simulate_population (best is reported)")
    ap.add_argument("--json", action="store_true", help="end with a JSON list of the rows")
    args = ap.parse_args(argv)
    if args.participants < 4 or args.strides < 1 or args.repeats < 1:
        ap.error("--participants must be >= 4, --strides and --repeats >= 1")
    print(f"classic split belt, {args.participants} participants x {args.strides} strides, "
          f"float64, {core_count()} cores; each path in a fresh process, one after the other")
    print(f"{'path':<40} {'devices':>7} {'wall s':>8} {'part-strides/s':>15} "
          f"{'run-only /s':>12} {'peak MB':>8}")
    rows = measure(args.participants, args.strides, args.repeats)
    for r in rows:
        name = r["path"] + (" (default)" if r.get("default") else "") + (
            f", {r['cache']} cache" if r.get("cache", "none") != "none" else "")
        run_only = r.get("run_participant_strides_per_s")
        run_only = "" if run_only is None else f"{run_only:,.0f}"
        peak = "" if r["peak_mb"] is None else f"{r['peak_mb']:.0f}"
        print(f"{name:<40} {r['devices']:>7} {r['wall_s']:>8.1f} "
              f"{r['participant_strides_per_s']:>15,.0f} {run_only:>12} {peak:>8}")
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
