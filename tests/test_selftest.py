"""``locad selftest``: the fingerprint's comparison, and the shipped fingerprint against
the current code on the machine that made it."""

import numpy as np
import pytest

import locad_jax
from locad_jax import cli
from locad_jax.tools import selftest


def test_differences_are_bitwise_per_column():
    ref = {"e": {"a": np.array([[1.0, np.nan]]), "b": np.array([[2.0, 3.0]])}}
    same = {"e": {"a": np.array([[1.0, np.nan]]), "b": np.array([[2.0, 3.0]])}}
    assert selftest.differences(same, ref) == []
    off = {"e": {"a": np.array([[1.0, np.nan]]), "b": np.array([[2.0, 3.0 + 3e-12]])}}
    (name, col, d, rel), = selftest.differences(off, ref)
    # 3 + 3e-12 rounds to a multiple of ulp(3) = 4.4e-16, so d is 3e-12 to 7.4e-5
    # relative; rel 1e-3 covers that representation error.
    assert (name, col) == ("e", "b") and d == pytest.approx(3e-12, rel=1e-3)
    assert rel == pytest.approx(1e-12, rel=1e-3)


def test_shipped_fingerprint_is_complete_and_exact():
    ref = selftest.load()
    assert set(ref["cases"]) == {n for n, _ in selftest.CASES}
    for cols in ref["cases"].values():
        assert set(cols) == set(selftest.COLUMNS)
        assert all(a.shape[0] == selftest.PARTICIPANTS and np.isfinite(a).all()
                   for a in cols.values())


def test_bitwise_equality_is_claimed_for_x86_64_cpus_with_avx2_and_the_reference_jax(monkeypatch):
    ref = selftest.load()["machine"]
    avx512 = dict(ref, cpu=dict(ref["cpu"], flags="avx avx2 avx512f fma sse4_2"))
    monkeypatch.setenv("XLA_FLAGS", f"{locad_jax.CPU_LOOP_FLAG} {locad_jax.CPU_ISA_FLAG}")
    assert selftest.not_covered(avx512, ref) is None
    assert "AVX2" in selftest.not_covered(dict(ref, cpu={"flags": "avx sse4_2"}), ref)
    assert "x86-64" in selftest.not_covered(dict(ref, machine="aarch64"), ref)
    assert "JAX" in selftest.not_covered(dict(ref, jax="0.0.1"), ref)
    monkeypatch.setenv("XLA_FLAGS", "")
    assert "limited to AVX2" in selftest.not_covered(avx512, ref)
    monkeypatch.setenv("XLA_FLAGS", locad_jax.CPU_ISA_FLAG)
    assert "loops" in selftest.not_covered(avx512, ref)


@pytest.mark.slow
def test_selftest_command(capsys):
    """Where bitwise equality is claimed (an x86-64 CPU with AVX2, XLA limited to AVX2,
    the reference's JAX; :func:`selftest.not_covered`): bitwise identical, exit 0.
    Elsewhere the command still runs and says how far off it is, naming both machines."""
    rc = cli.main(["selftest", "--quiet", "--no-compile-cache"])
    out = capsys.readouterr().out
    assert "reference: " in out and "this machine: " in out
    if selftest.not_covered(selftest.machine(), selftest.load()["machine"]) is None:
        assert rc == 0 and out.rstrip().endswith("bitwise identical")
    else:
        assert rc in (0, 1) and ("bitwise identical" in out or "largest difference" in out)
