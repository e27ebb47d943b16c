"""Wave-model identification studies, shared by the benchmark (benchmarks/bench_wave_id.py)
and the in-loop tests (tests/test_wave_id_loop.py), so both measure the same thing.

* **From the start in any sea** (:func:`start_run`, :func:`sea_matrix`): the in-process plant
  (fmus.vessel_plant, JONSWAP harmonic waves) of CS3 (model scale, Table 1 Froude-scaled or
  unscaled) or of the full-scale supply vessel (master/scenarios/supply_vessel.toml), one
  Table 1 sea (mid-band Hs and omega0) from one direction, open loop with the second-order
  drift and the bias walk off (the vessel holds psi = 0, so the sea the sensors see is
  stationary), the default sensor noise; the identifier of the mr_ekf FMU
  (:class:`fmus.mr_ekf.wave_id.WaveIdentifier`) records from t = 0 and updates the wave
  model of an MR-EKF; reported at 10 min full scale: the time of the first accepted
  estimate per DOF, omega0 and sigma of the model in use against the truth, and the
  verdict against the 3x-noise rule.
* **The Case 2 loop** (:func:`run_case2`): the plant and three MR-EKFs (correctly tuned,
  identified from a start 30 % low in omega0, left mistuned), bow-quartering sea, 5 Hz fixes
  with 1 mm noise (``POS_STD``), over two identification windows.

Truth per DOF (:func:`dof_truth`): the plant's *analytic* response spectrum
(``waves.response_spectra``, on its component band), its wave-motion std, and its 2nd-order
approximations (tests/helpers.py, independent of wave_id): by least squares of all three
parameters (:func:`tests.helpers.fossen_ls`, the identification's own criterion: the
reference the verdict uses) and Fossen's constrained one (omega0 = the spectrum's peak,
:func:`tests.helpers.fossen_grid`). The two agree within 3 % where the response spectrum is
peaked like (W1); they part where it is not (a yaw driven by the slope of waves much longer
than the hull, omega^4 S: a plateau, ``broadband``), and both are printed.

Units: rad/s, m, s; model scale unless named full scale.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fmus.mr_ekf import wave_id as W
from fmus.mr_ekf.ekf import EkfParams, MrEkf
from fmus.vessel_plant import model as plant_mod
from fmus.vessel_plant import waves as waves_mod
from fmus.vessel_plant.params import default_params
from tests.helpers import fossen_grid, fossen_ls

H = 0.1  # s, filter and loop step
POS_STD = 1e-3  # m, position-fix noise of the Case 2 loop (optical tracking as in MCLab)
DOFS = ("n", "e", "psi")
#: Table 1 mid-band seas, FULL scale: (Hs m, omega0 rad/s)
SEAS = {s: (0.5 * (W.TABLE1_HS_FULL[s][0] + W.TABLE1_HS_FULL[s][1]),
            0.5 * (W.TABLE1_BANDS_FULL[s][0] + W.TABLE1_BANDS_FULL[s][1])) for s in ("calm", "moderate", "high")}
DIRECTIONS = (0, 45, 90, 135, 180, 225, 270, 315)  # deg, direction the waves travel towards, {n}; psi = 0
#: the vessels and readings: (label, plant parameter source, interpretation)
VESSELS = ("cs3-froude", "cs3-unscaled", "supply", "supply-hull")
TEN_MIN_FULL = 600.0  # s full scale: the time by which the first estimate must hold
SNR_RULE = 3.0  # wave motion above 3x the sensor noise (per DOF): must be identified


# ----------------------------------------------------------------- the vessels
def vessel_plant_params(vessel: str) -> tuple[dict, float]:
    """(plant FMI parameters, Froude scale of the reading) of ``vessel``:

    cs3-froude   CS3 (plant defaults), Table 1 Froude-scaled to 1:30;
    cs3-unscaled CS3 with Table 1 as it stands (Hs 0.9 m on the 1:30 model);
    supply       the supply vessel of master/scenarios/supply_vessel.toml, full scale
                 (its plant parameters as the scenario gives them);
    supply-hull  the same with the wave averaging over its own waterplane (rao.length = its
                 L = 76.2 m, rao.beam = 18 m, the scenario's assumed hull), which the
                 scenario leaves at CS3's 2.27 m x 0.4 m."""
    if vessel == "cs3-froude":
        return {"sea.froude": True}, 30.0
    if vessel == "cs3-unscaled":
        return {"sea.froude": False}, 1.0
    if vessel in ("supply", "supply-hull"):
        from master.system.scenario import load_scenario

        known = default_params()
        p = {k: v for k, v in load_scenario("supply_vessel").fmu_parameters()["plant"].items() if k in known}
        if vessel == "supply-hull":
            p.update({"rao.length": float(p["L"]), "rao.beam": 18.0})
        return p, 1.0
    raise ValueError(f"vessel {vessel!r}: one of {VESSELS}")


def make_sea_plant(vessel: str, sea: str, direction_deg: float, seed: int) -> tuple[plant_mod.VesselPlant, float]:
    """The open-loop plant of ``vessel`` in the Table 1 mid-band ``sea`` from ``direction_deg``
    (drift and bias off: a stationary sea at psi = 0), and the reading's Froude scale."""
    p, scale = vessel_plant_params(vessel)
    hs, w0 = SEAS[sea]
    p = {**p, "seed": seed, "drift.enable": False, "bias.enable": False, "sea.Hs": hs, "sea.omega0": w0,
         "sea.dir": math.radians(direction_deg)}
    return plant_mod.VesselPlant(p), scale


@dataclass
class DofTruth:
    """The truth of one DOF (omega0 rad/s, sigma m or rad in Fossen's convention)."""

    std: float  # wave-motion std (m or rad)
    noise: float  # sensor-noise std (m or rad)
    ls: tuple[float, float, float]  # least-squares 2nd-order approximation (omega0, lambda, sigma)
    peak: tuple[float, float, float]  # Fossen's: omega0 = peak, sigma = sqrt(max S), lambda by LS

    @property
    def snr(self) -> float:
        return self.std / self.noise if self.noise > 0 else math.inf

    @property
    def broadband(self) -> bool:
        """The spectrum is not peaked like (W1): its two approximations differ by more than 10 %."""
        return abs(self.ls[0] / self.peak[0] - 1.0) > 0.10


def dof_truth(pl: plant_mod.VesselPlant) -> list[DofTruth]:
    """Per DOF n, e, psi: the truth of the plant's analytic response spectra (the vessel holds
    psi = 0, so the body frame is {n} and beta_r = beta)."""
    w0 = pl.w0
    w = np.linspace(pl.params["wave.band_lo"] * w0, pl.params["wave.band_hi"] * w0, 8001)
    spectra = waves_mod.response_spectra(w, pl.hs, w0, pl.params["sea.gamma"], pl.beta, pl.rao, *pl.hull)
    noise = (pl.params["pos.std"], pl.params["pos.std"], pl.params["head.std"])
    out = []
    for S, r in zip(spectra, noise):
        std = math.sqrt(float(np.trapezoid(S, w)))
        if std < 1e-12:  # no wave motion in this DOF (e.g. sway in head seas)
            out.append(DofTruth(std, r, (math.nan,) * 3, (math.nan,) * 3))
        else:
            out.append(DofTruth(std, r, fossen_ls(w, S), fossen_grid(w, S)))
    return out


# ----------------------------------------------------------------- from the start
@dataclass
class StartResult:
    vessel: str
    sea: str
    direction: float  # deg
    seed: int
    scale: float  # Froude scale of the reading (time at model scale = full scale / sqrt(scale))
    truth: list[DofTruth]
    status: list[int]  # per DOF at 10 min full scale (W.STATUS_*)
    first: list[float]  # s FULL scale: time of the first accepted estimate (nan: none)
    omega0: list[float]  # rad/s, model in use at 10 min
    sigma: list[float]  # Fossen convention (m or rad), model in use at 10 min
    snr_est: list[float]  # the identifier's own wave/noise estimate
    runs: int
    log: list[str] = field(default_factory=list)

    def err(self, k: int, ref: str = "ls") -> tuple[float, float]:
        """(omega0, sigma) relative errors of DOF k against its truth (``ls`` or ``peak``)."""
        tr = getattr(self.truth[k], ref)
        return self.omega0[k] / tr[0] - 1.0, self.sigma[k] / tr[2] - 1.0

    def verdict(self, k: int, tol_w: float = 0.10, tol_s: float = 0.25) -> str:
        """Against the rule: above SNR_RULE x the noise, identified within tolerance ('pass') or
        not ('FAIL'); below it, 'not identifiable' or an estimate (reported, no requirement)."""
        tr = self.truth[k]
        st = self.status[k]
        if tr.snr >= SNR_RULE:
            if st != W.STATUS_IDENTIFIED:
                return "FAIL (" + W.STATUS_NAMES[st] + ")"
            ew, es = self.err(k)
            return "pass" if abs(ew) <= tol_w and abs(es) <= tol_s else "FAIL"
        if st == W.STATUS_NOT_IDENTIFIABLE:
            return "ok (not identifiable)"
        return "below rule (" + W.STATUS_NAMES[st] + ")"


class _Stub:
    """The wave model of an MR-EKF, all the identifier touches (omega0, lam, sigma per DOF)."""

    def __init__(self, omega0, lam, sigma):
        self.set_wave_model(omega0, lam, sigma)

    def set_wave_model(self, omega0, lam, sigma):
        self.omega0, self.lam, self.sigma = (np.array(a, float) for a in (omega0, lam, sigma))


def start_run(vessel: str, sea: str, direction_deg: float, seed: int = 1, minutes: float = 10.0,
              filter_ekf: bool = False) -> StartResult:
    """The plant from t = 0 and the identifier of the mr_ekf FMU with its defaults for this
    reading (Table 1 band ``sea``, Froude scale, interval = window = 20 min full scale, the
    filter's R = the plant's sensor noise), starting from the filter's default wave model;
    ``minutes`` full scale. ``filter_ekf``: drive a real MrEkf (else only its wave model)."""
    pl, scale = make_sea_plant(vessel, sea, direction_deg, seed)
    truth = dof_truth(pl)
    ts = math.sqrt(scale)  # full-scale time / model-scale time
    rp, rh = pl.params["pos.std"] ** 2, pl.params["head.std"] ** 2
    lcfg = W.LoopConfig(interval=1200.0 / ts, window=1200.0 / ts, id=W.IdConfig(sea_state=sea, scale=scale))
    wid = W.WaveIdentifier(lcfg, noise_var={"n": rp, "e": rp, "psi": rh})
    if filter_ekf:
        ekf = MrEkf(EkfParams(r_pos=np.full(2, rp), r_psi=rh))
    else:
        ekf = _Stub([0.9 * ts] * 3, [0.1] * 3, [0.01] * 3)  # the filter's defaults: 0.9 rad/s full scale
    h = min(H, 1.0 / pl.params["head.rate"])
    t_end = minutes * 60.0 / ts
    lp = lh = None
    while pl.t <= t_end + 1e-9:
        d = pl.output_dict()
        pc, hc = d["pos.count"], d["head.count"]
        em = [d["eta_m.n"], d["eta_m.e"], d["eta_m.psi"]]
        wid.step(pl.t, em, pc != lp, hc != lh, ekf)
        if filter_ekf:
            ekf.step(em, pc, hc, [0.0] * 3, [0.0] * 3)
        lp, lh = pc, hc
        pl.step(h)
    q = W.FOSSEN_UNIT_NOISE_INTENSITY / lcfg.q_filter
    return StartResult(vessel, sea, direction_deg, seed, scale, truth, list(wid.status),
                       [t * ts for t in wid.first_identified], ekf.omega0.tolist(),
                       [float(s) / math.sqrt(q) for s in ekf.sigma], list(wid.snr), wid.runs, list(wid.log))


def sea_matrix(vessels=VESSELS, seas=("calm", "moderate", "high"), directions=DIRECTIONS, seed0: int = 1):
    """start_run over vessels x Table 1 seas x directions (one seed per direction)."""
    for v in vessels:
        for s in seas:
            for k, d in enumerate(directions):
                yield start_run(v, s, d, seed=seed0 + k)


# ----------------------------------------------------------------- the Case 2 loop
def plant_reference(pl):
    """Fossen's approximation (peak) of each analytic response spectrum (the vessel holds psi = 0,
    so the body frame is {n} and beta_r = beta)."""
    w0 = pl.w0
    w = np.linspace(pl.params["wave.band_lo"] * w0, pl.params["wave.band_hi"] * w0, 20001)
    spectra = waves_mod.response_spectra(w, pl.hs, w0, pl.params["sea.gamma"], pl.beta, pl.rao, *pl.hull)
    return [fossen_grid(w, S) for S in spectra]


def make_plant(seed, pos_std=POS_STD):
    # bow-quartering (150 deg) as the study was designed, so every DOF has wave motion to identify;
    # the plant's default runs the waves along the tank (head seas at psi = 0)
    return plant_mod.VesselPlant({"seed": seed, "pos.std": pos_std, "drift.enable": False,
                                  "bias.enable": False, "sea.Hs": 1.0, "sea.omega0": 0.9,
                                  "sea.dir": math.radians(150.0)})


def band_power(x, w0):
    om, G = W.welch_psd_rad(np.asarray(x) - np.mean(x), 1.0 / H, 256)
    m = (om > 0.5 * w0) & (om < 2.0 * w0)
    return float(np.trapezoid(G[m], om[m]))


def run_case2(seed):
    """Plant + three filters (tuned, identified from a start 30 % low, left mistuned) over two
    windows. Every identification is checked for a jump of the identified filter's x and P."""
    pl = make_plant(seed=seed)
    refs = plant_reference(pl)
    w_true = np.array([r[0] for r in refs])
    lam_true = np.array([r[1] for r in refs])
    sig_true = np.array([W.sigma_for_intensity(r[2], 1.0) for r in refs])  # filter: unit-intensity w_w
    R = dict(r_pos=np.full(2, POS_STD ** 2), r_psi=pl.params["head.std"] ** 2)
    good = MrEkf(EkfParams(omega0=w_true, lam=lam_true, sigma=sig_true, **R))
    off = dict(omega0=0.7 * w_true, lam=np.full(3, 0.1), sigma=sig_true, **R)  # omega0 30 % low
    idf, bad = MrEkf(EkfParams(**off)), MrEkf(EkfParams(**off))
    wid = W.WaveIdentifier(W.LoopConfig(), noise_var={"n": R["r_pos"][0], "e": R["r_pos"][1], "psi": R["r_psi"]})
    T = 2 * W.INTERVAL_DEFAULT + 1.0
    lp = lh = 0
    rec, runs = [], []  # runs: (t, fits, omega0 after, x and P unchanged by the update)
    for _ in range(int(T / H)):
        d = pl.output_dict()
        t = pl.t
        em = [d["eta_m.n"], d["eta_m.e"], d["eta_m.psi"]]
        pc, hc = d["pos.count"], d["head.count"]
        before = (idf.x.copy(), idf.P.copy())
        fits = wid.step(t, em, pc != lp, hc != lh, idf)
        if fits is not None:
            same = np.array_equal(before[0], idf.x) and np.array_equal(before[1], idf.P)
            runs.append((t, dict(fits), idf.omega0.copy(), same))
        lp, lh = pc, hc
        for f in (good, idf, bad):
            f.step(em, pc, hc, [0.0] * 3, [0.0] * 3)
        rec.append([t] + good.eta_hat.tolist() + idf.eta_hat.tolist() + bad.eta_hat.tolist())
        pl.step(H)
    return dict(rec=np.array(rec), runs=runs, w_true=w_true, wid=wid, w0=pl.w0)


def wave_content_db(r, t_from: float | None = None):
    """Per DOF, the wave-band power of eta_hat from ``t_from`` (default: the second window,
    after the first full-window identification) against the correctly tuned filter:
    (identified dB, mistuned dB)."""
    rec = r["rec"]
    t0 = W.INTERVAL_DEFAULT + 5.0 if t_from is None else t_from
    sel = rec[:, 0] >= t0
    out = []
    for j in range(3):
        p_good, p_id, p_bad = (band_power(rec[sel, 1 + 3 * k + j], r["w0"]) for k in range(3))
        out.append((10 * math.log10(p_id / p_good), 10 * math.log10(p_bad / p_good)))
    return out
