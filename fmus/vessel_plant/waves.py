"""First-order wave-frequency (WF) motion and second-order wave drift.

Two WF models, selected by the plant parameter ``wave.mode``:

1. JONSWAP harmonic sum (Fossen 2011, sec. 8.2 and 10.2.1; MSS ``waveSpectrum``):
   the wave elevation at the vessel origin is
       zeta(t) = sum_i a_i cos(omega_i t + phi_i),   a_i = sqrt(2 S(omega_i) d_omega)      (W1)
   with S the JONSWAP spectrum (W2) below, N >= 50 components on
   [band_lo, band_hi] * omega0, one random frequency per equal-width bin
   (stratified: omega_i = omega_lo + (i + u_i) d_omega, u_i ~ U(0,1)), so the sum has no
   repeat period, and phases phi_i ~ U(0, 2 pi). Both come from the seed only.
   The vessel is at zero speed (DP), so encounter frequency = wave frequency.

   Motion (simple RAO model, parameters rao.x, rao.y, rao.psi; CS3 RAOs are not published):
       x_w(t)   = rao_x   cos(beta_r)   sum_i a_i sin(theta_i)                              (W3)
       y_w(t)   = rao_y   sin(beta_r)   sum_i a_i sin(theta_i)
       psi_w(t) = rao_psi sin(2 beta_r) sum_i a_i k_i sin(theta_i),   k_i = omega_i^2 / g
   theta_i = omega_i t + phi_i, beta_r = beta - psi the wave propagation direction
   relative to the bow. sum a_i sin(theta_i) is the horizontal surface-particle displacement
   of deep-water Airy waves along the propagation direction (a freely floating body follows
   it in waves much longer than itself: rao = 1 is that long-wave limit); sum a_i k_i
   sin(theta_i) is the wave slope (rad), and the yaw excitation of a slender hull is largest
   in quartering seas (sin 2 beta_r). (x_w, y_w) is body-frame motion, rotated to {n} by
   R(psi_LF) in the plant.

   Finite hull (parameters rao.length L and rao.beam B; both 0 = point body). (W3) is the
   long-wave limit. A hull of waterplane L x B (a box, vertical sides) feels the wave
   averaged over its waterplane: each component i is multiplied by a Froude-Krylov factor
   (Journee & Massie 2001, Offshore Hydromechanics ch. 6, box barge; Faltinsen 1990 ch. 3,
   long-wave / slender-body approximation: the added-mass and diffraction force follow the
   same averaged fluid acceleration as the Froude-Krylov force):
       x_w, y_w:  a_i -> a_i F_i,    F_i = sinc(u_i) sinc(v_i)                               (W3a)
       psi_w:     a_i k_i -> a_i k_i G_i,
                  G_i = [L^2 g(u_i) sinc(v_i) - B^2 sinc(u_i) g(v_i)] / (L^2 - B^2)          (W3b)
   u_i = k_i L cos(beta_r) / 2,  v_i = k_i B sin(beta_r) / 2,  sinc(u) = sin(u)/u,
   g(u) = 3 (sin u - u cos u) / u^3 (g -> 1 - u^2/10 for u -> 0).
   Derivation: the pressure of component i is p ~ exp(-i k (x cos beta_r + y sin beta_r)) on
   the waterplane; the horizontal force is -int grad p dV and the yaw moment
   -int (x dp/dy - y dp/dx) dV. int_{-l/2}^{l/2} exp(-i kappa x) dx = l sinc(kappa l/2) and
   int x exp(-i kappa x) dx = -i (l^3 kappa / 12) g(kappa l/2); dividing by the long-wave
   limits (kappa -> 0) gives F and G (checked against quadrature in tests/test_plant_waves.py).
   F and G are 1 in waves much longer than the hull and cancel near lambda_wave = L cos(beta_r)
   (F) or 0.7 L cos(beta_r) (G), so yaw, driven by the slope omega^2 a_i, has a response
   spectrum omega^4 S G^2 that rolls off like a real yaw RAO instead of the omega^-1 tail of a
   point body. CS3 RAOs are not published; the box is the simplest hull with CS3's L and B.

2. The paper's linear model (4) (Fossen 2011 Sec. 8.2, linear wave response approximation):
   per DOF i in {n, e, psi}:   xi1' = xi2,  xi2' = -w0^2 xi1 - 2 lam w0 xi2 + K w,
   K = 2 lam w0 sigma, eta_WF,i = xi2 (READING-NOTES: C_w picks the 2nd state), with w
   unit-intensity white noise (E[w(t)w(s)] = 1 s * delta(t-s), so sigma carries m or rad).
   Stationary variance: Var(eta_WF,i) = lam w0 sigma^2.                                   (W4)
   Exactly discretised on the plant's internal grid (matrix exponential, Van Loan 1978 for
   the noise covariance); started from its stationary distribution.

JONSWAP (DNV-RP-C205 sec. 3.5.5; Fossen 2011 Sec. 8.2 / MSS waveSpectrum, with alpha = 5/16 Hs^2 w0^4 / g^2):
    S(w) = A_g (5/16) Hs^2 w0^4 w^-5 exp(-5/4 (w0/w)^4) gamma^exp(-(w-w0)^2/(2 s^2 w0^2))   (W2)
    s = 0.07 (w <= w0), 0.09 (w > w0),  A_g = 1 - 0.287 ln(gamma)
A_g normalises the peak enhancement so that int S dw ~= Hs^2/16 (DNV); without it (the
plain alpha of the brief) the variance would be ~1/A_g = 1.52 times too large at gamma=3.3.

Wave drift (Faltinsen 1990 ch. 5; Fossen 2011 sec. 10.2.2), model scale:
    F0(t) = rho g m0 * A(t)^2 / <A^2>,  A(t)^2 = (sum a_i cos th_i)^2 + (sum a_i sin th_i)^2   (W5)
    X_d = c_x L F0 cos(beta_r),  Y_d = c_y L F0 sin(beta_r),  N_d = -c_n L^2 F0 sin(2 beta_r)
m0 = sum a_i^2/2 is the elevation variance, so rho g m0 = rho g zeta_a^2/2 (regular wave
equivalent) is the mean drift force per metre of a fully reflecting wall. A(t)^2/<A^2> is the
squared wave-group envelope (Newman's approximation: only difference frequencies), the slow
variation; with ``drift.slow`` false F0 is constant. The force acts along the propagation
direction; the moment turns the hull towards beam seas (observed behaviour of drifting
ships). Coefficient defaults in params.py.

Frequency dependence of the drift (``drift.frequency_dependent``, default true). Mean drift
is the momentum flux of the waves the hull reflects, so a hull that reflects nothing feels
none: it vanishes in waves much longer than the hull's dimensions and tends to the
reflecting-wall value in short waves (Faltinsen 1990 ch. 5: a 2-D body in deep water feels
F = rho g A^2 |R|^2 / 2 per metre, Longuet-Higgins 1977). The approximation used: the hull
reflects like a fixed thin vertical barrier of the hull's draught T in deep water, whose
reflection coefficient is known in closed form (Ursell 1947):
    |R(kT)|^2 = pi^2 I1(kT)^2 / (pi^2 I1(kT)^2 + K1(kT)^2)                              (W6)
(I1, K1 modified Bessel functions). |R|^2 -> 1 for kT -> inf (short waves: the coefficients
c_x, c_y, c_n of (W5) are their short-wave values) and |R|^2 ~ (pi/2)^2 (kT)^4 -> 0 for
kT -> 0 (wave length >> T, hence >> the hull). Each component i contributes a_i^2 |R(k_i T)|^2,
so (W5) becomes F0 = rho g sum_i a_i^2 |R_i|^2 / 2 * A(t)^2/<A^2>: the slow envelope keeps
the elevation's (narrow-band approximation: R nearly constant across the spectrum's peak).
A barrier of draught T is the simplest body with CS3's draught; CS3's drift coefficients are
not published.
"""
from __future__ import annotations

import bisect
import math

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from ..common.errors import ParameterError
from . import rng as _rng

G = 9.81  # m/s^2
#: rotations of the held phasors exp(i theta_i) between two exact evaluations (HarmonicWaves.step_sums):
#: each rotation adds at most omega_max 5e-13 s (the offset key's rounding) + a few eps rad of phase error
PHASE_REANCHOR = 16
#: the finite hull's v = (B/2) k sin beta_r (eq. (W3b)) by its Taylor polynomial of V_TERMS terms when
#: every |v| <= V_POLY: the first term left out, V_POLY^16 / 17! = 4e-20, is below the rounding
V_POLY = 0.5
V_TERMS = 8


def drift_transfer(k, draft: float) -> np.ndarray:
    """|R(k T)|^2 of eq. (W6): the share of the short-wave drift a wave of wave number k
    (rad/m) exerts on a hull of draught T = draft (m). Exponentially scaled Bessel
    functions keep it finite for any kT >= 0 (0 at kT = 0)."""
    from scipy.special import i1e, k1e

    x = np.asarray(k, dtype=float) * float(draft)
    out = np.zeros_like(x)
    pos = x > 0
    xp = x[pos]
    ratio = k1e(xp) / (math.pi * i1e(xp)) * np.exp(-2.0 * xp)  # K1 / (pi I1)
    out[pos] = 1.0 / (1.0 + ratio * ratio)
    return out


def jonswap(w, hs: float, w0: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP wave spectrum S(w) (m^2 s/rad), eq. (W2); w, w0 in rad/s, hs in m."""
    w = np.asarray(w, dtype=float)
    out = np.zeros_like(w)
    pos = w > 0
    wp = w[pos]
    sig = np.where(wp <= w0, 0.07, 0.09)
    peak = gamma ** np.exp(-((wp - w0) ** 2) / (2.0 * sig**2 * w0**2))
    a_g = 1.0 - 0.287 * math.log(gamma)
    out[pos] = a_g * 5.0 / 16.0 * hs**2 * w0**4 * wp**-5 * np.exp(-1.25 * (w0 / wp) ** 4) * peak
    return out


def _sinc_g(u) -> tuple[np.ndarray, np.ndarray]:
    """(sinc u, g u) elementwise: sinc(u) = sin(u)/u and g(u) = 3 (sin u - u cos u) / u^3
    = 3 (sinc u - cos u) / u^2, eq. (W3b); the series 1 - u^2/6 + u^4/120 and
    1 - u^2/10 + u^4/280 for |u| < 1e-2 (where the closed forms cancel)."""
    u = np.asarray(u, dtype=float)
    small = np.abs(u) < 1e-2
    any_small = bool(small.any())
    us = np.where(small, 1.0, u) if any_small else u
    inv = 1.0 / us
    sinc = np.sin(us) * inv
    g = 3.0 * (sinc - np.cos(us)) * inv * inv
    if any_small:
        u2 = u * u
        sinc = np.where(small, 1.0 - u2 / 6.0 + u2 * u2 / 120.0, sinc)
        g = np.where(small, 1.0 - u2 / 10.0 + u2 * u2 / 280.0, g)
    return sinc, g


def _small_prefix(h: list, c: float) -> int:
    """How many of the ascending h_i >= 0 have h_i * c < 1e-2 (c >= 0): the components whose
    argument u_i = h_i c takes the series of :func:`_sinc_g`. The product rounds monotonically
    in h_i, so they are a prefix; each test is the same product as the array's."""
    n = len(h)
    if not h[0] * c < 1e-2:
        return 0
    if h[-1] * c < 1e-2:
        return n
    i = bisect.bisect_left(h, 1e-2 / c)
    while i < n and h[i] * c < 1e-2:
        i += 1
    while i > 0 and not h[i - 1] * c < 1e-2:
        i -= 1
    return i


def check_hull(length: float, beam: float) -> None:
    """Raise ParameterError unless (rao.length, rao.beam) is a point body (0, 0) or L > B >= 0."""
    if length == 0.0 and beam == 0.0:
        return
    if not (length > beam >= 0.0):
        raise ParameterError(f"'rao.length' = {length:g} m, 'rao.beam' = {beam:g} m: need rao.length > rao.beam >= 0 "
                             "(or both 0 for a point body); the yaw factor (W3b) divides by L^2 - B^2")


def hull_factors(k, cos_br, sin_br, length: float, beam: float) -> tuple[np.ndarray, np.ndarray]:
    """Froude-Krylov waterplane-averaging factors (F, G) of eqs. (W3a), (W3b).

    k: wave numbers (rad/m), any shape; cos_br, sin_br: cos and sin of the relative
    direction beta_r, broadcastable against k; length, beam in m. A point body
    (length = beam = 0) gives F = G = 1."""
    k = np.asarray(k, dtype=float)
    if length == 0.0 and beam == 0.0:
        one = np.ones(np.broadcast(k, np.asarray(cos_br)).shape)
        return one, one
    u = 0.5 * length * k * cos_br
    sg, gg = _sinc_g(np.stack(np.broadcast_arrays(u, 0.5 * beam * k * sin_br)))  # u and v in one pass
    su, sv, gu, gv = sg[0], sg[1], gg[0], gg[1]
    F = su * sv
    G = (length**2 * gu * sv - beam**2 * su * gv) / (length**2 - beam**2)
    return F, G


def response_spectra(w, hs: float, w0: float, gamma: float, beta_r: float, rao=(1.0, 1.0, 0.5),
                     length: float = 0.0, beam: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-sided rad/s spectra of the plant's body-frame WF motion (x_w m^2 s/rad, y_w m^2 s/rad,
    psi_w rad^2 s/rad) at relative wave direction beta_r (rad), eqs. (W2), (W3), (W3a), (W3b):
        S_x = (rao_x cos beta_r F)^2 S,  S_y = (rao_y sin beta_r F)^2 S,
        S_psi = (rao_psi sin 2 beta_r k G)^2 S,  k = w^2/g.
    The plant's harmonic sum is a sample of these (on its component band only)."""
    w = np.asarray(w, dtype=float)
    S = jonswap(w, hs, w0, gamma)
    k = w * w / G
    cb, sb = math.cos(beta_r), math.sin(beta_r)
    F, Gf = hull_factors(k, cb, sb, length, beam)
    rx, ry, rp = rao
    return (rx * cb * F) ** 2 * S, (ry * sb * F) ** 2 * S, (rp * 2.0 * sb * cb * k * Gf) ** 2 * S


class HarmonicWaves:
    """N-component JONSWAP harmonic sum, eq. (W1); everything drawn from the seed."""

    def __init__(self, hs: float, w0: float, gamma: float, n: int, band_lo: float, band_hi: float, seed: int):
        self.hs, self.w0, self.gamma, self.n = float(hs), float(w0), float(gamma), int(n)
        g = _rng.generator(seed, _rng.STREAM_HARMONICS)
        w_lo, w_hi = band_lo * w0, band_hi * w0
        dw = (w_hi - w_lo) / n
        self.w = w_lo + (np.arange(n) + g.random(n)) * dw  # rad/s, stratified random frequencies
        self.phi = g.random(n) * 2.0 * math.pi  # rad
        self.a = np.sqrt(2.0 * jonswap(self.w, hs, w0, gamma) * dw)  # m, component amplitudes
        self.k = self.w**2 / G  # rad/m, deep-water wave numbers
        self.ak = self.a * self.k  # rad, slope amplitudes a_i k_i
        self.m0 = float(np.sum(self.a**2) / 2.0)  # m^2, elevation variance of the sum
        self.a2_mean = float(np.sum(self.a**2))  # m^2, <A(t)^2>
        self._cache: dict = {}
        self._hull: dict = {}  # (L, B) -> the beta_r-independent part of (W3a), (W3b), see _hull_node
        self._ph: dict = {}  # t0 -> phases, see _phase
        self._sum_mats: dict = {}  # offset pattern -> (sum matrix, end rotation), see step_sums
        self.z_time = None  # s, time of the held phasors z (None: none held)
        self.z = None  # exp(i theta_i(z_time)), complex, see step_sums
        self.z_rot = 0  # rotations since z was last evaluated exactly

    def _offsets(self, times):
        """(t0, cos(omega_i s_k), sin(omega_i s_k)) with t0 = times[0], s_k = times[k] - t0 rounded
        to 1e-12 s (a phase error below 1e-10 rad); cached per offset pattern, which repeats
        every step."""
        t0 = float(times[0])
        key = tuple([round(float(t) - t0, 12) for t in times])
        E = self._cache.get(key)
        if E is None:
            ws = np.multiply.outer(np.array(key), self.w)
            E = (np.cos(ws), np.sin(ws))
            if len(self._cache) > 8:
                self._cache.clear()
            self._cache[key] = E
        return t0, E[0], E[1]

    def sums(self, times) -> np.ndarray:
        """Rows (zeta, sum a sin th, sum a k sin th) at each time (s): shape (3, len(times)).

        Evaluated by angle addition, theta_i(t0 + s_k) = theta_i(t0) + omega_i s_k (``_offsets``)."""
        t0, Ec, Es = self._offsets(times)
        c0, s0 = self._phase(t0)
        V = np.empty((self.n, 3))
        W = np.empty((self.n, 3))
        V[:, 0] = self.a * c0  # cos(th0 + w s) = c0 Ec - s0 Es ; sin(...) = s0 Ec + c0 Es
        V[:, 1] = self.a * s0
        V[:, 2] = self.ak * s0
        W[:, 0] = -V[:, 1]
        W[:, 1] = V[:, 0]
        W[:, 2] = self.ak * c0
        out = (Ec @ V + Es @ W).T
        return out

    def phasor(self, t: float) -> np.ndarray:
        """exp(i theta_i(t)), theta_i = omega_i t + phi_i (eq. (W1)): the exact phases as unit
        complex numbers, cos theta_i + i sin theta_i."""
        return np.exp(1j * (self.w * t + self.phi))

    def step_sums(self, times) -> tuple[list, np.ndarray, int]:
        """The rows of :meth:`sums` at the stage times of one plant step (as three lists) and
        the phasors exp(i theta_i) at times[-1], the next step's start, with their rotation
        count: the plant commits them with :meth:`hold_phase` when the step succeeds.

        The phasors z = exp(i theta(t0)) are the held ones when they are at t0 (the previous
        step's end), else exact (:meth:`phasor`). With x = (Re z_0, Im z_0, Re z_1, ...) and the
        angle addition of :meth:`sums`, every row is one product of a cached matrix with x:
            sum a cos theta(t0 + s) = sum a (Ec Re z - Es Im z),
            sum a sin theta(t0 + s) = sum a (Es Re z + Ec Im z)   (likewise with a k),
        Ec, Es = cos, sin(omega s), s the offsets rounded to 1e-12 s (as in :meth:`_offsets`).
        The phasors at the end are z exp(i omega s_end) (one complex product instead of cos and
        sin of every phase), evaluated exactly again every PHASE_REANCHOR rotations, so the
        rotation's rounding never accumulates beyond PHASE_REANCHOR (omega_max 5e-13 s + a few
        eps) rad (tests/test_perf_fastpaths.py). Same sums as :meth:`sums` to round-off (BLAS
        order instead of two matrix products)."""
        t0 = float(times[0])
        key = tuple([round((t - t0) * 1e12) for t in times])  # ps
        hit = self._sum_mats.get(key)
        if hit is None:
            ws = np.multiply.outer(np.array(key) / 1e12, self.w)
            Ec, Es = np.cos(ws), np.sin(ws)
            q = len(key)
            M = np.empty((3 * q, 2 * self.n))
            M[:q, 0::2] = self.a * Ec  # zeta
            M[:q, 1::2] = -self.a * Es
            M[q:2 * q, 0::2] = self.a * Es  # sum a sin theta
            M[q:2 * q, 1::2] = self.a * Ec
            M[2 * q:, 0::2] = self.ak * Es  # sum a k sin theta
            M[2 * q:, 1::2] = self.ak * Ec
            hit = (M, np.exp(1j * ws[-1]), q)
            if len(self._sum_mats) > 8:
                self._sum_mats.clear()
            self._sum_mats[key] = hit
        M, rot, q = hit
        if self.z_time == t0:
            z0, nrot = self.z, self.z_rot
        else:
            z0, nrot = self.phasor(t0), 0
        r = (M @ z0.view(np.float64)).tolist()
        if nrot + 1 >= PHASE_REANCHOR:
            z1, nrot = self.phasor(float(times[-1])), 0
        else:
            z1, nrot = z0 * rot, nrot + 1
        return [r[:q], r[q:2 * q], r[2 * q:]], z1, nrot

    def hold_phase(self, t: float, z: np.ndarray, n_rot: int) -> None:
        """Keep the phasors z = exp(i theta_i(t)) of :meth:`step_sums` for the step starting at t."""
        self.z_time, self.z, self.z_rot = float(t), z, int(n_rot)

    def hull_motion(self, times, cos_br, sin_br, length: float, beam: float, sth=None) -> tuple[list, list]:
        """Finite-hull displacement sum_i a_i F_i sin(theta_i) (m) and slope
        sum_i a_i k_i G_i sin(theta_i) (rad) at each time, eqs. (W3a), (W3b), for the relative
        wave direction (cos_br[j], sin_br[j]) at times[j] (L > B >= 0, not a point body).

        The same arithmetic as :func:`hull_factors` followed by the weighted sums, in fewer
        numpy calls (the plant's hot path: one node per step, where the per-call cost of
        numpy, not the 100 components, dominates), node by node (:meth:`_hull_node`).
        sth: sin theta_i at each time if the caller has them (the plant: its phasors at the
        step's end), else by the angle addition of :meth:`sin_theta`."""
        q = len(times)
        wk = self._hull.get((length, beam))
        if wk is None:
            wk = self._hull[(length, beam)] = self._hull_work(length, beam)
        # sin theta at a single time is the phase's own sine (the angle addition with offset 0
        # multiplies it by cos 0 = 1 and adds sin 0 cos theta = 0)
        if sth is None:
            sth = [self._phase(float(times[0]))[1]] if q == 1 else self.sin_theta(times)
        disp, slope = [], []
        for j in range(q):
            d, s = self._hull_node(wk, float(cos_br[j]), float(sin_br[j]), sth[j])
            disp.append(d)
            slope.append(s)
        return disp, slope

    @staticmethod
    def _hull_node(wk, cbr: float, sbr: float, sth: np.ndarray) -> tuple[float, float]:
        """(sum_i a_i F_i sin theta_i, sum_i a_i k_i G_i sin theta_i) at one node, eqs. (W3a),
        (W3b), with cos, sin beta_r = cbr, sbr and sth = sin theta_i at the node.

        What does not depend on beta_r is in wk (:meth:`_hull_work`): the halves (L/2) k and
        (B/2) k and the weights. u and v are one (2, n) array, so one sin, cos and reciprocal
        serve both. The series of :func:`_sinc_g` (|u| < 1e-2) is decided from constants: k is
        ascending (the frequencies are), so the series arguments of a row are a prefix
        (:func:`_small_prefix`), and only that prefix is evaluated by the series, sinc and g
        together (Horner). The results go into the rows R = [g(v)/3, sinc u, sinc v, g(u)/3]
        (the 3 of g and 1/(L^2 - B^2) are in the weights), so that the products of neighbours are
            R[0:3] R[1:4] = [sinc u g(v), sinc u sinc v, sinc v g(u)] / (3, 1, 3)
        and both sums are one product with sth of these rows times the constant weights
        [-3 B^2 a k / (L^2 - B^2), a, 3 L^2 a k / (L^2 - B^2)]:
            sum a F sin theta = sum a sinc u sinc v sin theta                        (W3a)
            sum a k G sin theta = sum a k [L^2 g(u) sinc v - B^2 sinc u g(v)] / (L^2 - B^2) sin theta  (W3b)
        The same factors as :func:`hull_factors` to a few ulps (the folded constants, Horner),
        summed in BLAS order (tests/test_perf_fastpaths.py)."""
        hk, cs, halves, wc, c_series, pv = wk
        n = hk.shape[1]
        R = np.empty((4, n))
        if halves is not None and halves[1][-1] * abs(sbr) <= V_POLY:
            # every |v| <= V_POLY (head and following seas): the v row by its Taylor polynomial in
            # sin^2 beta_r, one product with the constant (2, n, V_TERMS) coefficients; u closed form
            ssq = sbr * sbr
            pw = [1.0]
            for _ in range(V_TERMS - 1):
                pw.append(pw[-1] * ssq)
            R[2::-2] = pv @ pw  # sinc v, g(v)/3 (rows 2, 0)
            u = hk[0] * cbr  # (L/2) k cos beta_r
            ns = _small_prefix(halves[0], abs(cbr))
            if ns:
                seg = u[:ns]
                u2 = seg * seg
                if halves[0][0] * abs(cbr) < 1e-150:  # as _sinc_g: no closed form at u ~ 0
                    seg[...] = 1.0
            inv = 1.0 / u
            sinc = np.multiply(np.sin(u), inv, out=R[1])
            g = np.subtract(sinc, np.cos(u), out=R[3])
            g *= inv
            g *= inv  # g(u)/3 = (sinc - cos) / u^2
            if ns:
                c0, c1, c2 = c_series
                p = u2 * c2
                p += c1
                p *= u2
                p += c0
                R[1::2, :ns] = p  # sinc u, g(u)/3
        else:
            cs[0, 0] = cbr
            cs[1, 0] = sbr
            uv = hk * cs  # u = (L/2) k cos beta_r (row 0), v = (B/2) k sin beta_r (row 1)
            if halves is None:  # not ascending (never, with the stratified frequencies): the masks of _sinc_g
                sinc, g = _sinc_g(uv)
                R[1:3] = sinc
                R[3::-3] = g / 3.0
            else:
                series = []
                for r, c in ((0, abs(cbr)), (1, abs(sbr))):
                    ns = _small_prefix(halves[r], c)
                    if ns:
                        seg = uv[r, :ns]
                        series.append((r, ns, seg * seg))  # u^2 of the series
                        if halves[r][0] * c < 1e-150:  # as _sinc_g: no closed form at u ~ 0 (1/u, 1/u^2 overflow)
                            seg[...] = 1.0
                inv = 1.0 / uv
                sinc = np.multiply(np.sin(uv), inv, out=R[1:3])  # sinc u, sinc v
                g = sinc - np.cos(uv)
                g *= inv
                g *= inv  # g(u)/3, g(v)/3 = (sinc - cos) / u^2
                c0, c1, c2 = c_series
                for r, ns, u2 in series:  # 1 - u^2/6 + u^4/120 and (1 - u^2/10 + u^4/280)/3 (sinc, g/3)
                    p = u2 * c2
                    p += c1
                    p *= u2
                    p += c0
                    sinc[r, :ns] = p[0]
                    g[r, :ns] = p[1]
                R[3::-3] = g  # rows 3, 0
        C = R[0:3] * R[1:4]  # neighbours: sinc u g(v)/3, sinc u sinc v, sinc v g(u)/3
        C *= wc
        s2, d, s1 = (C @ sth).tolist()
        return d, s1 + s2

    def _hull_work(self, length: float, beam: float):
        """The beta_r-independent part of :meth:`_hull_node` (rad; weights m, rad; series coefficients)."""
        halves = (0.5 * length * self.k, 0.5 * beam * self.k)  # rad, u and v at cos, sin beta_r = 1
        lists = tuple(h.tolist() for h in halves)
        if any(x[i] > x[i + 1] for x in lists for i in range(self.n - 1)):
            lists = None
        den = length**2 - beam**2
        wc = np.stack((-3.0 * beam**2 / den * self.ak, self.a, 3.0 * length**2 / den * self.ak))
        c_series = (np.array([[1.0], [1.0 / 3.0]]), np.array([[-1.0 / 6.0], [-1.0 / 30.0]]),
                    np.array([[1.0 / 120.0], [1.0 / 840.0]]))
        # Taylor coefficients in sin^2 beta_r of sinc v and g(v)/3, v = (B/2) k sin beta_r:
        #   sinc v = sum_m (-1)^m v^2m / (2m+1)!,  g(v)/3 = sum_m (-1)^m 2 (m+1) v^2m / (2m+3)!
        hb2 = halves[1] ** 2
        pv = np.empty((2, self.n, V_TERMS))
        for m in range(V_TERMS):
            pv[0, :, m] = (-1) ** m / math.factorial(2 * m + 1) * hb2**m
            pv[1, :, m] = (-1) ** m * 2.0 * (m + 1) / math.factorial(2 * m + 3) * hb2**m
        return np.stack(halves), np.empty((2, 1)), lists, wc, c_series, pv

    def sin_theta(self, times) -> np.ndarray:
        """sin(theta_i) of every component at each time: shape (len(times), n), by the same
        cached angle addition as ``sums`` (the finite-hull motion (W3a, W3b) weights each
        component by a heading-dependent factor, so it needs them one by one)."""
        t0, Ec, Es = self._offsets(times)
        c0, s0 = self._phase(t0)
        return Ec * s0 + Es * c0

    def _phase(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """(cos theta_i(t0), sin theta_i(t0)), theta_i = omega_i t0 + phi_i. The last two t0
        are kept: the plant's motion at the end T of a step and the sums of the next step,
        which starts at T, need the same phases (the same expression, so the same doubles)."""
        hit = self._ph.get(t0)
        if hit is None:
            th0 = self.w * t0 + self.phi
            hit = (np.cos(th0), np.sin(th0))
            if len(self._ph) > 1:
                self._ph.pop(next(iter(self._ph)))
            self._ph[t0] = hit
        return hit


class LinearWaveModel:
    """Paper eq. (4): three 2nd-order WF models, exactly discretised with step dt (s).

    Knot j holds the state at t = j dt. The noise of step j -> j+1 is row j of the keyed
    stream STREAM_WAVE_LIN, so the realisation depends only on (seed, dt)."""

    def __init__(self, w0, lam, sigma, dt: float, seed: int):
        self.w0, self.lam, self.sigma = [float(x) for x in w0], [float(x) for x in lam], [float(x) for x in sigma]
        self.dt = float(dt)
        self.ad = []  # per DOF (a11, a12, a21, a22)
        self.ld = []  # per DOF Cholesky factor (l11, l21, l22) of the step covariance
        p0 = []
        for w, lm, sg in zip(self.w0, self.lam, self.sigma):
            A = np.array([[0.0, 1.0], [-w * w, -2.0 * lm * w]])
            K = 2.0 * lm * w * sg
            BBt = np.array([[0.0, 0.0], [0.0, K * K]])  # B q B^T with q = 1 s
            # Van Loan (1978): expm([[-A, BqB'], [0, A']] dt) = [[., Ad^-1 Qd], [0, Ad']]
            vl = expm(np.block([[-A, BBt], [np.zeros((2, 2)), A.T]]) * dt)
            Ad = vl[2:, 2:].T
            Qd = Ad @ vl[:2, 2:]
            Qd = 0.5 * (Qd + Qd.T)
            l11 = math.sqrt(max(Qd[0, 0], 0.0))
            l21 = Qd[1, 0] / l11 if l11 > 0 else 0.0
            l22 = math.sqrt(max(Qd[1, 1] - l21 * l21, 0.0))
            self.ad.append(tuple(float(x) for x in Ad.ravel()))
            self.ld.append((l11, l21, l22))
            P = solve_continuous_lyapunov(A, -BBt) if K > 0 else np.zeros((2, 2))  # stationary covariance
            p0.append(0.5 * (P + P.T))
        self.p_stat = p0
        # stationary initial state from its own keyed draw (stream 6, block 0)
        z = _rng.generator(seed, 6).standard_normal(6)
        x0 = []
        for i, P in enumerate(p0):
            try:
                Lc = np.linalg.cholesky(P)
            except np.linalg.LinAlgError:
                Lc = np.zeros((2, 2))
            x0.extend((Lc @ z[2 * i:2 * i + 2]).tolist())
        self.noise = _rng.KeyedNormal(seed, _rng.STREAM_WAVE_LIN, 6)
        self.j = 0  # index of the knot in self.x
        self.x = [float(v) for v in x0]  # xi at knot j: (xi1, xi2) per DOF

    def advance(self, j: int, x: list) -> list:
        """State at knot j+1 from knot j (pure: does not change self)."""
        z = self.noise.row(j)
        out = []
        for d in range(3):
            a11, a12, a21, a22 = self.ad[d]
            l11, l21, l22 = self.ld[d]
            x1, x2 = x[2 * d], x[2 * d + 1]
            z1, z2 = z[2 * d], z[2 * d + 1]
            out.append(a11 * x1 + a12 * x2 + l11 * z1)
            out.append(a21 * x1 + a22 * x2 + l21 * z1 + l22 * z2)
        return out

    def stationary_std(self) -> list[float]:
        """sqrt(lam w0 sigma^2) per DOF, eq. (W4) (m, m, rad)."""
        return [math.sqrt(lm * w * sg * sg) for w, lm, sg in zip(self.w0, self.lam, self.sigma)]
