"""Populations shard across a host's devices: two CPU devices give the one-device numbers, bitwise.

The two-device run is a subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` set before JAX is
imported; this process (one device) computes the reference.
"""

import json
import mmap
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from locad_jax import Config, Params, participant_keys, simulate_population
from locad_jax.workflows import experiments
from locad_jax.workflows import runner
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT

#: Past the learner's first fits (stride 31 on: the Cholesky solve, where a one-device
#: and a multi-device program once rounded differently) and its first refresh (stride 60).
N = 70
CODE = """
import json, sys
import numpy as np
import jax
from locad_jax import Config, Params, participant_keys, simulate_population
from locad_jax.workflows import experiments
from locad_jax.workflows import runner
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT
r = runner.run(experiments.get("classic-split-belt"), 20, seed=1, n_strides={N})
res = simulate_population(participant_keys(0, 3), Params(), CLASSIC_SPLIT_BELT.schedule(),
                          Config(n_strides={N}, record=("J", "theta_end")))
big = simulate_population(participant_keys(0, 4), Params(), CLASSIC_SPLIT_BELT.schedule(),
                          Config(n_strides={N}, record=("J", "theta_end")))
out = {{"run_" + k: v for k, v in r.records.items()}}
out.update({{"pop_" + k: np.asarray(v) for k, v in res.records.items()}})
np.savez(sys.argv[1], **out)
shards = {{str(s.device): s.data.shape[0] for s in big.records["J"].addressable_shards}}
print(json.dumps({{"devices": jax.local_device_count(), "shards": shards}}))
""".format(N=N)


@pytest.mark.slow   # two processes, each compiling two programs
def test_two_host_devices_give_the_one_device_numbers_bitwise(tmp_path):
    assert jax.local_device_count() == 1
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    path = tmp_path / "two.npz"
    out = subprocess.run([sys.executable, "-c", CODE, str(path)], env=env, capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["devices"] == 2
    assert sorted(info["shards"].values()) == [2, 2]   # 4 rows, 2 on each device
    r = runner.run(experiments.get("classic-split-belt"), 20, seed=1, n_strides=N)
    res = simulate_population(participant_keys(0, 3), Params(), CLASSIC_SPLIT_BELT.schedule(),
                              Config(n_strides=N, record=("J", "theta_end")))
    two = np.load(path)
    ours = {"run_" + k: v for k, v in r.records.items()}
    ours.update({"pop_" + k: np.asarray(v) for k, v in res.records.items()})
    assert set(two.files) == set(ours)
    for k in ours:   # the runner's blocks (one per device) and a padded population (3 -> 4 rows)
        np.testing.assert_array_equal(two[k], ours[k], err_msg=k)


HANG = """
import jax
from locad_jax import Config, Params, participant_keys, simulate_population
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT
res = simulate_population(participant_keys(0, 1024), Params(), CLASSIC_SPLIT_BELT.schedule(),
                          Config(n_strides=40, record=("J",)))
print(jax.local_device_count(), int(res.fallen.sum()), bool(jax.numpy.isfinite(res.records["J"]).all()))
"""


def test_a_large_population_on_two_host_devices_does_not_hang():
    """1,024 rows on 2 CPU devices of a 2-core machine finish (a batched LAPACK call of 512
    factorisations, split by jaxlib over its thread pool, once hung here; the learner now
    calls no library)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    try:
        out = subprocess.run([sys.executable, "-c", HANG], env=env, capture_output=True,
                             text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("1,024 participants on 2 host devices did not finish in 240 s (hang)")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["2", "0", "True"]


def test_the_runner_copies_a_chunk_s_rows_into_its_own_pages():
    dst = runner.host_array((6, 5, 2), np.float64)
    assert dst.shape == (6, 5, 2) and dst.dtype == np.float64 and dst.flags.writeable
    dst[:] = -1.0
    x = jax.numpy.arange(24.0).reshape(4, 3, 2)
    runner.copy_rows(dst, x, 1, 2)
    np.testing.assert_array_equal(dst[1:5, 2:5], np.asarray(x))
    assert (dst[0] == -1).all() and (dst[5] == -1).all() and (dst[:, :2] == -1).all()
    # each entry of the trailing axes is one contiguous plane (a table column is a view)
    assert dst[..., 1].flags.c_contiguous and np.shares_memory(dst[..., 1].reshape(-1), dst)
    four = runner.host_array((4, 3, 2, 2), np.float64)
    assert four.shape == (4, 3, 2, 2) and four[..., 1, 0].flags.c_contiguous
    assert runner.host_array((0, 3), bool).shape == (0, 3)
    assert runner.host_array((2, 3), bool).dtype == bool


def test_reserved_memory_is_handed_out_in_disjoint_arrays_then_let_go():
    runner.reserve(3 * 4096)
    a = runner.host_array((100,), np.float64)          # 800 bytes, then 832 with alignment
    b = runner.host_array((10, 3), bool)
    assert not np.shares_memory(a, b)
    assert _owner(a) is _owner(b) and a.flags.writeable and b.flags.writeable
    a[:] = 1.0
    b[:] = True
    assert (a == 1.0).all() and b.all()
    c = runner.host_array((4096,), np.float64)         # more than is left: its own pages
    assert _owner(c) is not _owner(a) and runner._RESERVED[0] is None
    runner.reserve(4096)
    runner.reserve(1024)                               # that much already reserved: kept
    first = runner._RESERVED[0]
    assert first is not None and runner._RESERVED[2] == 4096
    runner.release()
    assert runner._RESERVED[0] is None
    assert _owner(runner.host_array((8,), np.float64)) is not first.result()


def test_the_records_memory_reserved_is_what_the_run_keeps():
    rec = ("J", "theta_end", "p_good", "fallen")       # 8 + 16 + 64 + 1 bytes per stride
    assert runner.record_bytes(rec, 32, 10) == 32 * 10 * 89 + 64 * 4
    res = runner.run_population(participant_keys(0, 3), Params(), CLASSIC_SPLIT_BELT.schedule(),
                                20, record=rec)
    assert runner._RESERVED[0] is None                 # let go after the run
    assert {k: v.shape for k, v in res.records.items()} == {
        "J": (3, 20), "theta_end": (3, 20, 2), "p_good": (3, 20, 8), "fallen": (3, 20)}
    owners = {id(_owner(v)) for v in res.records.values()}
    assert len(owners) == 1 and isinstance(_owner(res.records["J"]), mmap.mmap)   # one reserve


def _owner(a):
    """The object that owns an array's memory (the end of its chain of bases)."""
    while isinstance(a, np.ndarray) and a.base is not None:
        a = a.base
    return a.obj if isinstance(a, memoryview) else a
