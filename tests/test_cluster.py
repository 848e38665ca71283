"""A sweep on a local Dask cluster: a worker killed mid-sweep, bitwise the single-process run.

The program is compiled once, by the single-process run (``locad sweep`` in a
subprocess, writing JAX's persistent compilation cache to a temporary
folder); the workers load it from there, so the test costs one compile plus
the workers' start-up (import, tracing, loading the compiled program: about
9 s of CPU each; the killed worker's replacement pays it again).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pandas as pd
import pytest

distributed = pytest.importorskip("distributed")

from locad_jax import cli
from locad_jax.workflows import cluster
from locad_jax.workflows import sweep  # noqa: E402

EXPERIMENT = """
name = "tiny-tied"
strides = 24
[[phase]]
seconds = 600
v1 = 0.35
"""
SPEC = """
experiment = "tiny.toml"
participants = 2
seed = 3
strides = 24
[grid]
learning_rate = [0.0, 2.4e-4]
"""


def _sorted(df):
    return df.sort_values(["point", "participant", "stride"]).reset_index(drop=True)


@pytest.mark.slow   # one compile plus three worker start-ups: ~45 s on a quiet 2-core machine
def test_cluster_sweep_survives_a_killed_worker_bitwise(tmp_path):
    (tmp_path / "tiny.toml").write_text(EXPERIMENT)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"), LOCAD_NO_COMPILE_CACHE="0")
    one = subprocess.run([sys.executable, "-m", "locad_jax.cli", "sweep", str(spec), "--out",
                          str(tmp_path / "one"), "--chunk-rows", "1", "--quiet"],
                         env=env, capture_output=True, text=True)
    assert one.returncode == 0, one.stderr
    cache = str(tmp_path / "cache" / "locad_jax" / "jax")
    assert os.listdir(cache)
    out = tmp_path / "many"
    parts = lambda: sorted((out / "strides").glob("part-*.parquet"))  # noqa: E731
    # cluster.connect: a LocalCluster of worker processes (one thread each) on 127.0.0.1,
    # no dashboard, as `locad sweep --workers 2` makes it.
    with cluster.connect(workers=2) as client:
        pids = client.run(os.getpid)
        errors = []

        def go():
            try:
                sweep.run_sweep(spec, str(out), False, chunk_rows=1, client=client,
                                compile_cache_dir=cache)
            except Exception as err:   # reported by the assertion below
                errors.append(err)

        thread = threading.Thread(target=go)
        thread.start()
        deadline = time.monotonic() + 60
        busy = []
        while not busy and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys and w in pids]
            time.sleep(0.05)
        assert busy, "no task reached a worker"
        os.kill(pids[busy[0]], signal.SIGKILL)   # a crash: the scheduler reschedules its task
        written_at_kill = len(parts())
        thread.join(600)
        assert not thread.is_alive() and not errors, errors
        assert written_at_kill < 4
        man = json.loads((out / "manifest.json").read_text())
        assert sorted(man["chunks"]) == ["0", "1", "2", "3"]
        assert len(parts()) == 4 and not list((out / "strides").glob(".tmp*"))
        a, b = _sorted(sweep.load(tmp_path / "one")), _sorted(sweep.load(out))
        assert len(a) == 2 * 2 * 24
        pd.testing.assert_frame_equal(a, b, check_exact=True)
        # A second run has nothing to do: no task, no part rewritten.
        stamps = [p.stat().st_mtime_ns for p in parts()]
        sweep.run_sweep(spec, str(out), False, chunk_rows=1, client=client)
        assert [p.stat().st_mtime_ns for p in parts()] == stamps
    # A client that died after a chunk was written but before the manifest noted
    # it: the part file's own record counts, the chunk is not run again.
    man["chunks"].pop("2")
    (out / "manifest.json").write_text(json.dumps(man))
    sweep.run_sweep(spec, str(out), False, chunk_rows=1)
    assert [p.stat().st_mtime_ns for p in parts()] == stamps
    assert sorted(json.loads((out / "manifest.json").read_text())["chunks"]) == ["0", "1", "2", "3"]


def test_cluster_flags_checked_before_anything_runs(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    assert cli.main(["sweep", str(spec), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1",
                     "--out", str(tmp_path / "o")]) == 2
    assert "--scheduler ADDRESS or --workers N" in capsys.readouterr().err
    assert cli.main(["sweep", str(spec), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--workers=0" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
