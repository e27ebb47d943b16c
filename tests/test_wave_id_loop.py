"""Wave-model identification in the loop.

Case 2 conditions (moderate sea, Table 1, Froude-scaled 1:30), in-process plant
(fmus.vessel_plant, JONSWAP harmonic waves) and MR-EKF (fmus.mr_ekf.ekf), open loop:
no thrust, and the second-order drift and the bias random walk of the plant are
switched off, so the vessel holds its heading and the sea state seen by the sensors
is stationary (with drift on and no DP control the hull turns by ~60 deg in 219 s,
which changes the encounter angle: that is the heading trigger's business, tested
separately). Position fixes 5 Hz with 1 mm noise (optical tracking as in MCLab; the
plant's DGPS-class default of 1 cm hides the sway wave peak, see
test_default_sensor_noise_is_refused_not_misfitted).

"Correctly tuned" filter: the 2nd-order approximation (Fossen 2011 Sec. 8.2.4) of the
plant's *analytic* response spectra per DOF (``waves.response_spectra``, eqs. W3-W3b:
surge/sway (rao cos/sin beta F)^2 S(w), yaw (rao_psi sin 2 beta k G)^2 S(w), with the
finite-hull factors F and G of CS3's waterplane), S the JONSWAP of the plant on its
component band [0.5, 3] w0; omega0 is the response spectrum's peak and lambda is found
here by grid search, independent of wave_id.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.mr_ekf import wave_id as W
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from fmus.vessel_plant import model as plant_mod
from master.studies.wave_id_study import H, POS_STD, make_plant, plant_reference, run_case2, wave_content_db
from tests.helpers import Fmu


@pytest.fixture(scope="module")
def case2_run():
    return run_case2(seed=5)


def test_reidentification_within_one_window(case2_run):
    r = case2_run
    # the first identification happens when one window (20 min full scale) is recorded
    assert r["t_id"] == pytest.approx(W.INTERVAL_DEFAULT, abs=2 * H)
    _, _, fits, w_after = r["jumps"]
    for i, d in enumerate(("n", "e", "psi")):
        assert fits[d].ok, fits[d].reason
        assert abs(w_after[i] / r["w_true"][i] - 1) <= 0.10, (d, w_after[i], r["w_true"][i])
    assert r["wid"].runs == 2


def test_update_has_no_jump_in_the_estimates(case2_run):
    (x0, P0), (x1, P1), _, _ = case2_run["jumps"]
    assert np.array_equal(x0, x1) and np.array_equal(P0, P1)


def test_lf_wave_content_within_3db_of_the_tuned_filter(case2_run):
    for d, (db_id, db_bad) in zip(("n", "e", "psi"), wave_content_db(case2_run)):
        assert db_id <= 3.0, (d, db_id)
        # the re-identified filter is clearly better than the mistuned one it started as:
        # the test can fail (measured over seeds 1, 2, 5: better by 2.6-4.9 dB)
        assert db_bad > db_id + 1.5, (d, db_id, db_bad)


def test_default_sensor_noise_is_refused_not_misfitted():
    """With the plant's default 1 cm position noise the sway wave peak (beta = 150 deg:
    sin^2 = 0.25 of the elevation spectrum) is barely above the white floor: the known
    noise floor (filter R) is used and the sway fit is refused, never accepted with a
    wrong lambda."""
    pl = make_plant(seed=3, pos_std=0.01)
    wid = W.WaveIdentifier(W.LoopConfig(), noise_var={"n": 1e-4, "e": 1e-4, "psi": pl.params["head.std"] ** 2})
    ekf = MrEkf(EkfParams(r_pos=np.full(2, 1e-4)))
    w_before = ekf.omega0.copy()
    lp = lh = 0
    fits = None
    while fits is None:
        d = pl.output_dict()
        fits = wid.step(pl.t, [d["eta_m.n"], d["eta_m.e"], d["eta_m.psi"]], d["pos.count"] != lp,
                        d["head.count"] != lh, ekf)
        lp, lh = d["pos.count"], d["head.count"]
        pl.step(H)
    assert not fits["e"].ok
    assert ekf.omega0[1] == w_before[1]
    assert any("wave model e kept" in m for m in wid.log)


# ----------------------------------------------------------------- triggers
def _feed(wid, ekf, t_end, psi_of_t, t0=0.0, fs=10.0, seed=0):
    """2nd-order wave motion in all DOFs at 10 Hz (pos on every other sample)."""
    rng = np.random.default_rng(seed)
    fits_at = []
    n = int(round((t_end - t0) * fs))
    for k in range(n):
        t = t0 + k / fs
        em = [0.01 * math.sin(4.9 * t) + 1e-3 * rng.standard_normal(),
              0.01 * math.cos(5.1 * t) + 1e-3 * rng.standard_normal(), psi_of_t(t)]
        if wid.step(t, em, k % 2 == 0, True, ekf) is not None:
            fits_at.append(t)
    return fits_at


def test_interval_and_heading_triggers():
    cfg = W.LoopConfig(interval=1000.0, window=60.0, heading_threshold=math.radians(10))
    wid = W.WaveIdentifier(cfg)
    # small heading wander (3 deg) and a 20 deg turn at t = 150 s
    psi = lambda t: math.radians(3) * math.sin(0.05 * t) + (math.radians(20) if t >= 150 else 0.0)  # noqa: E731
    at = _feed(wid, None, 400.0, psi)
    # no identification before the interval elapses, except 60 s after the turn
    assert len(at) == 1 and at[0] == pytest.approx(150.0 + 60.0, abs=0.3)
    assert wid.heading_triggers == 1
    # the interval trigger alone: every `interval` s once the window is full
    wid2 = W.WaveIdentifier(W.LoopConfig(interval=100.0, window=60.0))
    at2 = _feed(wid2, None, 350.0, lambda t: 0.0)
    assert at2 == pytest.approx([100.0, 200.0, 300.0], abs=0.15)


def test_loop_config_errors_name_the_parameter():
    with pytest.raises(W.ParameterError, match="wave_id.interval"):
        W.LoopConfig(interval=0.0).validate()
    with pytest.raises(W.ParameterError, match="wave_id.heading_threshold"):
        W.LoopConfig(heading_threshold=-1.0).validate()


# ----------------------------------------------------------------- through FMI
def _sim_wave(w0, lam, sig, fs, T, seed):
    """Exact discretisation of (4), unit intensity (the filter's convention)."""
    from scipy import linalg
    A = np.array([[0.0, 1.0], [-w0 ** 2, -2 * lam * w0]])
    E = np.array([[0.0], [2 * lam * w0 * sig]])
    F = linalg.expm(np.block([[-A, E @ E.T], [np.zeros((2, 2)), A.T]]) / fs)
    Ad = F[2:, 2:].T
    Qd = Ad @ F[:2, 2:]
    L = np.linalg.cholesky(0.5 * (Qd + Qd.T))
    rng = np.random.default_rng(seed)
    x = np.zeros(2)
    y = np.empty(int(T * fs))
    for k in range(y.size):
        y[k] = x[1]
        x = Ad @ x + L @ rng.standard_normal(2)
    return y


def test_fmu_reidentifies_and_state_round_trip(fmu_dir):
    path = fmu_dir / "mr_ekf.fmu"
    if not path.exists():
        pytest.skip("mr_ekf FMU not built")
    w_true, lam, sig = 5.2, 0.1, 0.02  # model scale; filter convention sigma (unit intensity)
    y = _sim_wave(w_true, lam, sig, 10.0, 200.0, 1)
    params = {"wave_id.enabled": True, "wave_id.interval": 80.0, "wave_id.window": 80.0,
              "wave_id.sea_state": 2, "wave.omega0.n": 0.7 * w_true, "R.n": 1e-8}
    with Fmu(path, params=params) as f:
        def drive(k0, k1):
            for k in range(k0, k1):
                f.set("eta_m.n", y[k])
                f.set("pos.count", k + 1)
                f.set("head.count", k + 1)
                f.step(0.1)
        drive(0, 780)
        assert f.get("wave_id.runs") == 0 and f.get("wave_id.omega0.n") == pytest.approx(0.7 * w_true)
        s = f.fmu.getFMUstate()
        t0 = f.t
        drive(780, 900)
        assert f.get("wave_id.runs") == 1, f.messages
        w_id = f.get("wave_id.omega0.n")
        assert abs(w_id / w_true - 1) < 0.10
        assert f.get("wave.omega0.n") == w_id  # the tunable parameter shows the model in use
        first = [f.get(n) for n in ("eta_hat.n", "eta_wf_hat.n", "wave_id.sigma.n", "P.trace")]
        f.fmu.setFMUstate(s)
        f.t = t0
        drive(780, 900)
        assert [f.get(n) for n in ("eta_hat.n", "eta_wf_hat.n", "wave_id.sigma.n", "P.trace")] == first
        assert any("wave_id" in m and "identified" in m for m in f.messages)
        f.fmu.freeFMUstate(s)


def test_case2_through_the_master_reidentifies(system_dir, tmp_path):
    """The Case 2 criterion of wave identification end to end: the paper system (.ssd, three FMUs, DTVSC in
    closed loop) with the filter's omega0 set 30 % below the sea's peak and wave_id on, seeds
    1-3, 300 s. After the first window (219 s) each DOF is either re-identified to within
    10 % of the peak of the plant's analytic response spectrum (the vessel holds psi ~ 0, so
    beta_r = 150 deg) or refused and kept unchanged. Yaw is accepted in every seed; surge and
    sway in at least 5 of 6 fits (measured: sway refused in seed 3, its wave motion of about
    1 mm std being at the level of the 1 mm fix noise). Measured omega0 / peak: surge
    0.92-0.94, sway 0.94, yaw 0.98-0.99. Heading noise is the plant's default 0.2 deg."""
    from master.studies.timeseries import read_timeseries
    from master.studies.runner import run_scenario
    from master.system.scenario import load_scenario
    sc = load_scenario("case2")
    w_start = 0.7 * sc.model_omega0()
    # this test's sea runs bow-quartering (150 deg), not along the tank as the paper cases: every DOF
    # then has wave motion to identify
    plant = {**sc.fmu_parameters()["plant"], "sea.dir": math.radians(150.0)}
    truth = plant_reference(plant_mod.VesselPlant({k: plant[k] for k in ("sea.Hs", "sea.omega0", "sea.dir")}))
    ekf = {"wave_id.enabled": True, "wave_id.sea_state": 2, "R.n": POS_STD ** 2, "R.e": POS_STD ** 2}
    ekf.update({f"wave.omega0.{k}": w_start for k in ("n", "e", "psi")})
    accepted = {"n": 0, "e": 0, "psi": 0}
    for seed in (1, 2, 3):
        out = tmp_path / f"case2_{seed}"
        s = run_scenario(sc, out, fmu_dir=system_dir, stop_time=300.0, plots=False, seed=seed,
                         parameters={"ekf": ekf, "plant": {"pos.std": POS_STD, "sea.dir": plant["sea.dir"]}})
        assert s["error"] is None
        ts = read_timeseries(out / "timeseries.csv")
        runs = ts["ekf.wave_id.runs"]
        assert runs[-1] == 1 and ts["time"][int(np.argmax(runs >= 1))] == pytest.approx(W.INTERVAL_DEFAULT, abs=0.2)
        assert np.max(np.abs(ts["plant.eta_lf.psi"])) < math.radians(10)  # beta_r stays ~150 deg
        n_upd = 0
        for j, d in enumerate(("n", "e", "psi")):
            w_id = ts[f"ekf.wave_id.omega0.{d}"][-1]
            if abs(w_id / w_start - 1) > 1e-6:  # the CSV holds 9 significant digits
                n_upd += 1
                accepted[d] += 1
                assert abs(w_id / truth[j][0] - 1) <= 0.10, (seed, d, w_id, truth[j][0])
        assert ts["ekf.wave_id.updates"][-1] == n_upd
        assert ts["ekf.wave_id.refusals"][-1] == 3 - n_upd
        # the run folder keeps what the filter said about each DOF
        log = (out / "fmu_log.txt").read_text()
        assert log.count("wave model") == 3 and "wave model psi identified" in log, log
    assert accepted["psi"] == 3 and accepted["n"] + accepted["e"] >= 5, accepted
