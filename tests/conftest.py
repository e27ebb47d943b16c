"""Shared fixtures. FMUs are built once per test session into a temp folder."""
from __future__ import annotations

import os

# Same BLAS configuration as the dpcosim CLI (master/cli/__init__.py), set before numpy is
# imported, so in-process runs and the subprocesses tests start agree bit for bit.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib  # noqa: E402

import pytest

from master.system import build
from tests.helpers import PRODUCT_FMUS


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Folder holding every FMU of this checkout, built once.

    An FMU whose module does not import, or that does not build, is an error of
    every test using this fixture, never a silent skip: all of them are part of
    the product."""
    out = tmp_path_factory.mktemp("fmus")
    broken = []
    for name in PRODUCT_FMUS:
        mod = build.FMU_SPECS[name][0]
        try:
            importlib.import_module(mod)
            build.build_fmu(name, out)
        except Exception as e:  # noqa: BLE001 - reported, with every other broken FMU, as one failure
            broken.append(f"{name} ({mod}): {type(e).__name__}: {e}")
    if broken:
        pytest.fail("FMUs of this checkout that do not import or build: " + "; ".join(broken), pytrace=False)
    return out


@pytest.fixture(scope="session")
def system_dir(tmp_path_factory):
    """Complete `dpcosim build` output: FMUs plus SystemStructure.ssd etc."""
    out = tmp_path_factory.mktemp("system")
    build.build_all(out)
    return out
