"""The dtvsc FMU through fmpy: validation, no feedthrough, state round trip,
design rejection and step-size check, and agreement with the in-process model."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus.dtvsc.controller import DtvscController
from tests.helpers import Fmu

OUTS = ([f"thrust_cmd[{i}]" for i in range(1, 7)] + [f"alpha_cmd[{i}]" for i in range(1, 7)]
        + [f"{b}.{d}" for b in ("tau_c", "tau_ach", "tau_unmet") for d in "XYN"]
        + [f"{b}.{d}" for b in ("s", "tau_eq", "tau_n", "nu_d") for d in "uvr"]
        + [f"{b}.{d}" for b in ("tau_I", "eta_d") for d in ("n", "e", "psi")])


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    """Only this FMU (the session fixture fmu_dir builds all, so one broken
    sibling would hide these results)."""
    from master.system.build import build_fmu
    return build_fmu("dtvsc", tmp_path_factory.mktemp("dtvsc_fmu"))


def test_validates_clean(fmu):
    assert validate_fmu(str(fmu)) == []


def test_outputs_have_no_direct_feedthrough(fmu):
    md = read_model_description(str(fmu))
    names = {v.name for v in md.modelVariables}
    for o in md.outputs:
        assert o.dependencies == [], o.variable.name
    for n in OUTS + ["rho.u", "alloc.feasible"]:
        assert n in names


def _drive(f, k0, k1):
    rows = []
    for k in range(k0, k1):
        f.set("eta_hat.n", 0.01 * np.sin(0.1 * k))
        f.set("eta_hat.e", -0.005 * k * 0.1)
        f.set("eta_hat.psi", 0.02 * np.cos(0.05 * k))
        f.set("nu_hat.u", 0.003 * np.cos(0.1 * k))
        f.set("thruster_failed[3]", k > 25)
        f.step(0.1)
        rows.append(f.get_many(OUTS))
    return rows


def test_fmu_state_round_trip_is_bit_identical(fmu):
    with Fmu(fmu) as f:
        f.set("eta_ref.n", 1.0)
        f.set("eta_ref.psi", 0.5)
        _drive(f, 0, 20)
        st = f.fmu.getFMUstate()
        t_saved = f.t
        a = _drive(f, 20, 40)
        f.fmu.setFMUstate(st)
        f.t = t_saved
        b = _drive(f, 20, 40)
        assert a == b  # bit-identical floats
        # serialized state too
        ser = f.fmu.serializeFMUstate(st)
        st2 = f.fmu.deSerializeFMUstate(ser)
        f.fmu.setFMUstate(st2)
        f.t = t_saved
        c = _drive(f, 20, 40)
        assert a == c
        f.fmu.freeFMUstate(st)
        f.fmu.freeFMUstate(st2)


def test_fmu_matches_in_process_model(fmu):
    """The adapter only maps variables: outputs equal the plain model's."""
    m = DtvscController()
    with Fmu(fmu) as f:
        f.set("eta_ref.n", 0.5)
        for k in range(15):
            eta = np.array([0.001 * k, 0.0, 0.01])
            nu = np.array([0.01, 0.0, 0.0])
            for n, v in zip(("eta_hat.n", "eta_hat.e", "eta_hat.psi"), eta):
                f.set(n, v)
            f.set("nu_hat.u", nu[0])
            f.step(0.1)
            o = m.step(eta, nu, np.array([0.5, 0.0, 0.0]))
        assert f.get("thrust_cmd[1]") == o.thrust[0]
        assert f.get("alpha_cmd[2]") == o.alpha[1]
        assert f.get("s.v") == o.s[1]
        assert f.get("tau_c.N") == o.tau_c[2]
        assert f.get("rho.r") == m.rho[2]
        assert f.get("thrust_cmd[5]") == 0.0  # unused thruster slot


_REFUSE_SCRIPT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from tests.helpers import Fmu
f = Fmu(sys.argv[2], params={sys.argv[3]: float(sys.argv[4])}, init=False, instance="bad")
try:
    f.fmu.exitInitializationMode()
    init_status = "ok"
except Exception as e:  # fmi2Error: the FMU's binary returns the refusal
    init_status = str(e)
init_msgs = list(f.messages)
try:
    f.step(0.1)
    stepped = True
except Exception:
    stepped = False
print(json.dumps({"init": init_msgs, "init_status": init_status, "all": f.messages, "stepped": stepped}),
      flush=True)
f.close()
"""


@pytest.mark.parametrize("par,val", [("lambda2.u", 1.5), ("theta.r", 1.0), ("Ts", 0.0), ("M[1,1]", -5.0),
                                     ("rho_margin.v", -1.0)])
def test_invalid_design_refused_at_initialization(fmu, par, val):
    """Adapter policy (fmus/common/adapter.py): exitInitializationMode logs the
    reason naming the parameter and returns fmi2Error, and every doStep is then
    refused with that reason; freeing the instance is safe.

    One instance per subprocess: with pythonfmu 0.7.0, several refused
    instances in one process corrupt the heap (a segfault after 2-4 of them,
    seen for mr_ekf too, not specific to this FMU; reported as an open problem)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)
    r = subprocess.run([sys.executable, "-c", _REFUSE_SCRIPT, root, str(fmu), par, repr(val)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    name = par.replace("rho_margin", "rho")
    assert any(name in m and "refused" in m for m in out["init"]), out
    assert "status 3" in out["init_status"], out
    assert not out["stepped"]
    assert any("doStep" in m and name in m for m in out["all"]), out


def test_step_size_other_than_Ts_is_discarded_with_message(fmu):
    with Fmu(fmu) as f:
        f.step(0.1)
        with pytest.raises(Exception):
            f.step(0.05)
        assert any("'Ts'" in m for m in f.messages)
