"""Each FMU's outputs do not depend on the host's BLAS threads (fmus/common/blas_threads.py).

The cross-check inputs (master/system/crosscheck.py) are replayed through each built FMU
in fresh processes, one with OPENBLAS_NUM_THREADS=1 and one with 2 (each process reads
the variable when numpy and scipy load their OpenBLAS, before any FMU runs): every output
at every step must be the same double. Without the FMU's own thread setting, dtvsc's
outputs differed by up to 2.7e-6 N from t = 3.6 s (tau_c.Y).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import PRODUCT_FMUS

REPLAY = """
import json, sys
from pathlib import Path
from master.system import crosscheck as cc
fmu = Path(sys.argv[1])
names, _types, rows, h = cc.input_table(fmu)
table = cc.stamped_rows(rows, h, cc.STOP_TIME)
out_names, ref = cc.replay(fmu, table, names, cc.STOP_TIME, h)
print(json.dumps({"names": out_names, "rows": ref}))
"""


def _replay(fmu: Path, threads: int) -> dict:
    env = dict(os.environ)
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[v] = str(threads)
    r = subprocess.run([sys.executable, "-c", REPLAY, str(fmu)], env=env, capture_output=True, text=True,
                       timeout=600, cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", PRODUCT_FMUS)
def test_outputs_are_the_same_with_one_and_two_blas_threads(fmu_dir, name):
    fmu = Path(fmu_dir) / f"{name}.fmu"
    one, two = _replay(fmu, 1), _replay(fmu, 2)
    assert one["names"] == two["names"] and len(one["rows"]) == len(two["rows"]) > 50
    diff = [(r1[0], n, a, b) for r1, r2 in zip(one["rows"], two["rows"])
            for n, a, b in zip(one["names"], r1[1:], r2[1:]) if a != b]
    assert not diff, f"{len(diff)} outputs differ, first {diff[:3]}"


def test_the_fmu_sets_every_openblas_in_its_process_to_one_thread():
    """In a process started with two BLAS threads, single_thread() finds numpy's and
    scipy's OpenBLAS and leaves each at one (reported as changed from 2)."""
    code = ("import numpy, scipy.linalg, scipy.optimize\n"
            "from fmus.common.blas_threads import single_thread\n"
            "print(sorted(single_thread().values()), single_thread())\n")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr
    if not sys.platform.startswith("linux"):
        pytest.skip("the thread setting reads /proc/self/maps (Linux)")
    first, again = r.stdout.strip().rsplit(" ", 1)[0], r.stdout.strip().rsplit(" ", 1)[1]
    assert first.startswith("[2") and again == "{}", r.stdout  # changed from 2 threads; then nothing left to do
