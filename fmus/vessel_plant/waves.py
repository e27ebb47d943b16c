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
   K = 2 lam w0 sigma, eta_WF,i = xi2 (docs/PAPER.md#eq-4: C_w picks the 2nd state), with w
   unit-intensity white noise (E[w(t)w(s)] = 1 s * delta(t-s), so sigma carries m or rad).
   Stationary variance: Var(eta_WF,i) = lam w0 sigma^2.                                   (W4)
   Exactly discretised on the plant's internal grid (matrix exponential, Van Loan 1978 for
   the noise covariance); started from its stationary distribution.

JONSWAP (DNV-RP-C205 sec. 3.5.5; Fossen 2011 Sec. 8.2 / MSS waveSpectrum, with alpha = 5/16 Hs^2 w0^4 / g^2):
    S(w) = A_g (5/16) Hs^2 w0^4 w^-5 exp(-5/4 (w0/w)^4) gamma^exp(-(w-w0)^2/(2 s^2 w0^2))   (W2)
    s = 0.07 (w <= w0), 0.09 (w > w0),  A_g = 1 - 0.287 ln(gamma)
A_g normalises the peak enhancement so that int S dw ~= Hs^2/16 (DNV); without it (the
plain alpha = 5/16 Hs^2 w0^4 / g^2) the variance would be ~1/A_g = 1.52 times too large at gamma=3.3.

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

import math

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from ..common.errors import ParameterError
from . import rng as _rng

G = 9.81  # m/s^2
#: rotations of the held phasors exp(i theta_i) between two exact evaluations (HarmonicWaves.step_sums):
#: each rotation adds at most omega_max 5e-13 s (the offset key's rounding) + a few eps rad of phase error
PHASE_REANCHOR = 16
#: the finite hull's factors (W3a)-(W3b) as functions of beta_r (HullInterpolant): Chebyshev interpolants of
#: degree HULL_DEGREE on windows of half-width w = HULL_KAPPA_W / kappa_max rad, kappa_max = (k_max / 2)
#: sqrt(L^2 + B^2); the truncation bound of this pair is about 1e-17 of the amplitude (HullInterpolant)
HULL_DEGREE = 10
HULL_KAPPA_W = 0.2
HULL_MAX_HALF = 0.05  # rad, the widest window (short hulls, long waves)
HULL_WINDOWS = 16  # interpolants kept (each at most 2 (HULL_DEGREE + 1) x n floats)
#: Chebyshev terms whose whole contribution is at most this share of the amplitude are left out (2 eps; the top
#: coefficients of the degree-10 interpolant are the rounding of the values at the points, ~1e-16)
HULL_DROP = 2.0 * 2.0**-52
#: the Taylor series of sinc u and g(u) below |u| = 1 with SERIES_TERMS terms: the first term left out,
#: 1 / 21! = 2e-20, is below the rounding (the closed form g = 3 (sinc - cos) / u^2 loses 6 eps / u^2)
SERIES_TERMS = 10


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


def _sinc_g_series(u) -> tuple[np.ndarray, np.ndarray]:
    """(sinc u, g u) as :func:`_sinc_g`, accurate to a few ulps everywhere: the Taylor series
        sinc u = sum_m (-1)^m u^2m / (2m+1)!,   g(u) = 3 sum_m (-1)^m 2 (m+1) u^2m / (2m+3)!
    to SERIES_TERMS terms (Horner in u^2) where |u| < 1, the closed forms elsewhere (where
    3 (sinc - cos) / u^2 loses at most 6 eps / u^2 <= 6 eps). :func:`_sinc_g` switches at
    |u| = 1e-2 and loses up to 6e4 eps in g just above it; HullInterpolant is built on this."""
    u = np.asarray(u, dtype=float)
    small = np.abs(u) < 1.0
    us = np.where(small, 1.0, u)
    inv = 1.0 / us
    sinc = np.sin(us) * inv
    g = 3.0 * (sinc - np.cos(us)) * inv * inv
    u2 = u * u
    ps = np.full(u.shape, (-1.0) ** (SERIES_TERMS - 1) / math.factorial(2 * SERIES_TERMS - 1))
    pg = np.full(u.shape, (-1.0) ** (SERIES_TERMS - 1) * 6.0 * SERIES_TERMS / math.factorial(2 * SERIES_TERMS + 1))
    for m in range(SERIES_TERMS - 2, -1, -1):
        ps = ps * u2 + (-1.0) ** m / math.factorial(2 * m + 1)
        pg = pg * u2 + (-1.0) ** m * 6.0 * (m + 1) / math.factorial(2 * m + 3)
    return np.where(small, ps, sinc), np.where(small, pg, g)


def check_hull(length: float, beam: float) -> None:
    """Raise ParameterError unless (rao.length, rao.beam) is a point body (0, 0) or L > B >= 0."""
    if length == 0.0 and beam == 0.0:
        return
    if not (length > beam >= 0.0):
        raise ParameterError(f"'rao.length' = {length:g} m, 'rao.beam' = {beam:g} m: need rao.length > rao.beam >= 0 "
                             "(or both 0 for a point body); the yaw factor (W3b) divides by L^2 - B^2")


def hull_factors(k, cos_br, sin_br, length: float, beam: float, sinc_g=_sinc_g) -> tuple[np.ndarray, np.ndarray]:
    """Froude-Krylov waterplane-averaging factors (F, G) of eqs. (W3a), (W3b).

    k: wave numbers (rad/m), any shape; cos_br, sin_br: cos and sin of the relative
    direction beta_r, broadcastable against k; length, beam in m. A point body
    (length = beam = 0) gives F = G = 1. sinc_g: the evaluation of (sinc, g), :func:`_sinc_g`
    or the more accurate :func:`_sinc_g_series`."""
    k = np.asarray(k, dtype=float)
    if length == 0.0 and beam == 0.0:
        one = np.ones(np.broadcast(k, np.asarray(cos_br)).shape)
        return one, one
    u = 0.5 * length * k * cos_br
    sg, gg = sinc_g(np.stack(np.broadcast_arrays(u, 0.5 * beam * k * sin_br)))  # u and v in one pass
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
        self._hull: dict = {}  # (L, B) -> HullInterpolant of (W3a), (W3b)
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
        M, rot, q = self.sum_matrix(tuple([round((t - t0) * 1e12) for t in times]))  # offsets in ps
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

    def sum_matrix(self, key: tuple) -> tuple[np.ndarray, np.ndarray, int]:
        """(M, rot, q) of :meth:`step_sums` for the offsets key (integers, ps): the (3 q x 2 n) matrix
        of the rows zeta, sum a sin theta, sum a k sin theta against (Re z_0, Im z_0, ...) and the
        end rotation exp(i omega s_end); cached per offset pattern."""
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
        return hit

    def hold_phase(self, t: float, z: np.ndarray, n_rot: int) -> None:
        """Keep the phasors z = exp(i theta_i(t)) of :meth:`step_sums` for the step starting at t."""
        self.z_time, self.z, self.z_rot = float(t), z, int(n_rot)

    def hull_motion(self, times, cos_br, sin_br, length: float, beam: float, sth=None) -> tuple[list, list]:
        """Finite-hull displacement sum_i a_i F_i sin(theta_i) (m) and slope
        sum_i a_i k_i G_i sin(theta_i) (rad) at each time, eqs. (W3a), (W3b), for the relative
        wave direction (cos_br[j], sin_br[j]) at times[j] (L > B >= 0, not a point body; the pair is
        taken as the angle beta_r = atan2(sin_br, cos_br)).

        The weighted factors a_i F_i and a_i k_i G_i depend on beta_r only: they come from
        :class:`HullInterpolant` (one product with the interpolant's coefficients per node instead
        of sinc and g of 2 n arguments). sth: sin theta_i at each time if the caller has them (the
        plant: its phasors at the step's end), else by the angle addition of :meth:`sin_theta`."""
        at = self.hull_interpolant(length, beam).at
        sth = self.node_sin_theta(times) if sth is None else sth
        disp, slope = [], []
        for j in range(len(times)):
            d, s = at(float(cos_br[j]), float(sin_br[j]), sth[j])
            disp.append(d)
            slope.append(s)
        return disp, slope

    def hull_interpolant(self, length: float, beam: float) -> "HullInterpolant":
        """The :class:`HullInterpolant` of this sea for an L x B waterplane (m), made once."""
        hi = self._hull.get((length, beam))
        if hi is None:
            hi = self._hull[(length, beam)] = HullInterpolant(self.k, self.a, self.ak, length, beam)
        return hi

    def node_sin_theta(self, times):
        """sin theta_i of every component at each time (rows): :meth:`sin_theta`, or at a single
        time the phase's own sine (the angle addition with offset 0 multiplies it by cos 0 = 1
        and adds sin 0 cos theta = 0, the same doubles)."""
        return [self._phase(float(times[0]))[1]] if len(times) == 1 else self.sin_theta(times)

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


class HullInterpolant:
    """The finite hull's weighted sums (W3a)-(W3b) at any relative wave direction beta_r:
        sum_i a_i F_i(beta_r) sin theta_i,   sum_i a_i k_i G_i(beta_r) sin theta_i.
    The weights c_i(beta_r) = a_i F_i, a_i k_i G_i depend on beta_r only, so each is replaced by
    its Chebyshev interpolant of degree p = HULL_DEGREE on a window of half-width w around a
    fixed centre m 2w (m = round(beta_r / 2w)), built once per window from the factors of
    :func:`hull_factors` (:func:`_sinc_g_series`) at the p + 1 Chebyshev points; with
    x = (beta_r - m 2w) / w in [-1, 1]
        sum_i c_i(beta_r) sin theta_i = sum_m T_m(x) (K_m . sin theta),   K_m = Chebyshev coefficients
    one (2 (p + 1) x n) matrix-vector product per node. The result is a function of beta_r
    alone (the window is fixed by beta_r, whatever came before).

    Error (Trefethen 2013, Approximation Theory and Approximation Practice, Thm 8.2): c_i is
    analytic; in the strip |Im beta| <= Y, |F_i|, |G_i| (L^2 - B^2) / (L^2 + B^2) <= exp(kappa_i sinh Y),
    kappa_i = (k_i / 2) sqrt(L^2 + B^2) (F and g are averages of exp(i k (x cos beta + y sin beta))
    over the waterplane), so on the Bernstein ellipse of rho, Y = w (rho - 1/rho) / 2, and
        |c_i - p_i| <= 4 W_i exp(kappa_i sinh Y) rho^-p / (rho - 1),
    W_i = a_i or a_i k_i (L^2 + B^2) / (L^2 - B^2). With kappa_max w = HULL_KAPPA_W = 0.2 and
    p = 10 this is about 1e-17 W_i (1.2e-17 at most for Cases 1-3; :meth:`truncation_bound`). Rounding: the
    factors at the points to a few ulps, the coefficients and the Chebyshev sum within
    (p + 1) (Lebesgue constant 2.5) eps of W_i, the product in BLAS order n eps."""

    def __init__(self, k, a, ak, length: float, beam: float):
        self.k, self.length, self.beam = np.asarray(k, float), float(length), float(beam)
        self.wd, self.ws = np.asarray(a, float), np.asarray(ak, float)  # m, rad: the weights of F and G
        self.kappa = 0.5 * math.hypot(length, beam) * float(np.max(self.k))  # rad/rad
        self.half = min(HULL_KAPPA_W / self.kappa, HULL_MAX_HALF) if self.kappa > 0 else HULL_MAX_HALF  # rad, w
        self.spacing = 2.0 * self.half  # rad, between window centres
        self.inv_spacing, self.inv_half = 1.0 / self.spacing, 1.0 / self.half
        self.n1 = HULL_DEGREE + 1
        th = (np.arange(self.n1) + 0.5) * (math.pi / self.n1)
        self.x_nodes = np.cos(th)  # Chebyshev points of the first kind on [-1, 1]
        cheb = np.cos(np.outer(np.arange(self.n1), th)) * (2.0 / self.n1)  # (2 / (p+1)) T_m(x_j)
        cheb[0] *= 0.5
        self.cheb = cheb
        self.amp_d = float(np.sum(self.wd))  # m, sum_i W_i of F
        self.amp_s = float(np.sum(self.ws)) * (length**2 + beam**2) / (length**2 - beam**2)  # rad, of G
        self._windows: dict = {}  # m -> (K, degree), see coefficients

    def truncation_bound(self, p: int = HULL_DEGREE) -> float:
        """max over the ellipses rho in (1, 1e4] of 4 exp(kappa_max sinh Y) rho^-p / (rho - 1):
        the interpolant's error relative to W_i (see the class)."""
        best = math.inf
        for rho in np.geomspace(1.0 + 1e-3, 1e4, 4000):
            e = self.kappa * math.sinh(self.half * (rho - 1.0 / rho) / 2.0) - p * math.log(rho)
            if e < 700.0:
                best = min(best, 4.0 * math.exp(e) / (rho - 1.0))
        return best

    def coefficients(self, m: int) -> tuple[np.ndarray, int]:
        """(K, q) of the window centred at beta_r = m 2w: rows 0..q of K the Chebyshev
        coefficients of a_i F_i, rows q+1..2q+1 those of a_i k_i G_i, up to the degree q <= p
        beyond which the coefficients' whole contribution sum_(m > q) sum_i |K_mi| (|T_m| <= 1,
        |sin theta| <= 1) is below HULL_DROP of the amplitude sum_i W_i (head and following
        seas, where beta_r is near a stationary point of k L cos beta_r, need fewer terms)."""
        hit = self._windows.get(m)
        if hit is None:
            beta = m * self.spacing + self.half * self.x_nodes
            F, G = hull_factors(self.k, np.cos(beta)[:, None], np.sin(beta)[:, None], self.length, self.beam,
                                _sinc_g_series)
            Kd, Ks = self.cheb @ (F * self.wd), self.cheb @ (G * self.ws)
            tail = np.maximum(np.cumsum(np.sum(np.abs(Kd), 1)[::-1])[::-1] / self.amp_d,
                              np.cumsum(np.sum(np.abs(Ks), 1)[::-1])[::-1] / self.amp_s)  # tail[j]: rows >= j
            q = self.n1 - 1
            while q > 1 and tail[q] <= HULL_DROP:
                q -= 1
            hit = (np.vstack((Kd[:q + 1], Ks[:q + 1])), q)
            if len(self._windows) >= HULL_WINDOWS:
                self._windows.pop(next(iter(self._windows)))
            self._windows[m] = hit
        return hit

    def at(self, cbr: float, sbr: float, sth) -> tuple[float, float]:
        """(sum_i a_i F_i sin theta_i, sum_i a_i k_i G_i sin theta_i) at cos, sin beta_r = cbr, sbr."""
        br = math.atan2(sbr, cbr)  # rad
        m = round(br * self.inv_spacing)
        hit = self._windows.get(m)
        K, q = hit if hit is not None else self.coefficients(m)
        x = (br - m * self.spacing) * self.inv_half
        r = K.dot(sth).tolist()
        # Clenshaw: b_j = c_j + 2 x b_(j+1) - b_(j+2), sum_j c_j T_j(x) = c_0 + x b_1 - b_2
        x2 = x + x
        bd = bd2 = bs = bs2 = 0.0
        for j in range(q, 0, -1):
            bd, bd2 = r[j] + x2 * bd - bd2, bd
            bs, bs2 = r[q + 1 + j] + x2 * bs - bs2, bs
        return r[0] + x * bd - bd2, r[q + 1] + x * bs - bs2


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
