"""The few signal-processing steps of the wave identification, in numpy.

The identification (``wave_id``) needs a linear detrend, a Hann window, Welch's PSD and a
zero-phase Butterworth high-pass. ``scipy.signal`` has all four, but importing it also
imports ``scipy.stats``: about 2.9 G instructions (callgrind), some 0.6 s of every FMU
load on a quiet machine, more than the rest of the filter's start-up. These are the same
algorithms as scipy's, written with the same operations in the same order where the order
matters, so they agree with scipy to round-off (tests/test_wave_id_dsp.py compares them
with scipy.signal on random signals, lengths and orders):

* :func:`detrend_linear`: least-squares straight line removed (``scipy.signal.detrend``,
  type "linear").
* :func:`hann`: the periodic Hann window (``scipy.signal.get_window("hann", n)``).
* :func:`welch`: Welch (1967) averaged modified periodogram, one-sided density
  (``scipy.signal.welch``, mean detrend per segment, no padding or boundary extension).
* :func:`butter_highpass_sos`: Butterworth high-pass by the bilinear transform with
  pre-warping, as second-order sections (``scipy.signal.butter(..., "highpass",
  output="sos")``; Oppenheim & Schafer, Discrete-Time Signal Processing, 3rd ed., 7.1-7.3).
* :func:`sosfiltfilt`: forward-backward filtering with odd extension and steady-state
  initial conditions (``scipy.signal.sosfiltfilt``; Gustafsson 1996 for the initial
  conditions' idea, scipy's default padding).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dtbtrs as _dtbtrs


def detrend_linear(x) -> np.ndarray:
    """x minus its least-squares straight line (same units as x)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    A = np.ones((n, 2))
    A[:, 0] = np.arange(1, n + 1, dtype=float) / n
    coef = np.linalg.lstsq(A, x, rcond=None)[0]
    return x - A @ coef


def hann(n: int) -> np.ndarray:
    """Periodic Hann window of n points (for spectral analysis: the symmetric window of
    n + 1 points without its last point)."""
    if n <= 0:
        return np.zeros(0)
    if n == 1:
        return np.ones(1)
    fac = np.linspace(-math.pi, math.pi, n + 1)
    w = 0.5 + 0.5 * np.cos(fac)
    return w[:-1]


def welch(x, fs: float, nperseg: int, noverlap: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(f in Hz, one-sided PSD in units(x)^2/Hz) by Welch's method: Hann segments of nperseg
    samples overlapping by noverlap (default half), each segment's mean removed, the
    periodograms averaged. fs: sampling rate (Hz)."""
    x = np.asarray(x, dtype=float)
    nperseg = int(nperseg)
    if nperseg > x.shape[0]:
        nperseg = x.shape[0]
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    if not 0 <= noverlap < nperseg:
        raise ValueError(f"noverlap = {noverlap} must be in [0, nperseg = {nperseg})")
    win = hann(nperseg)
    scale = 1.0 / (fs * (win * win).sum())
    step = nperseg - noverlap
    nseg = (x.shape[0] - noverlap) // step
    seg = np.lib.stride_tricks.as_strided(x, shape=(nseg, nperseg), strides=(step * x.strides[0], x.strides[0]),
                                          writeable=False)
    d = seg - seg.mean(axis=-1, keepdims=True)
    r = np.fft.rfft(d * win, n=nperseg)
    p = (np.conjugate(r) * r) * scale
    if nperseg % 2:
        p[..., 1:] *= 2
    else:
        p[..., 1:-1] *= 2  # the Nyquist bin is its own mirror
    f = np.fft.rfftfreq(nperseg, 1.0 / fs)
    return f, p.real.mean(axis=0)


def butter_highpass_sos(order: int, wn: float) -> np.ndarray:
    """Second-order sections [b0 b1 b2 1 a1 a2] (one per row) of the digital Butterworth
    high-pass of the given order with its -3 dB point at wn (a fraction of Nyquist, 0 < wn < 1).

    Analog prototype poles p = -exp(i pi m / (2 N)), m = -N+1, -N+3, ..., N-1; low-pass to
    high-pass s -> w0 / s with w0 = 4 tan(pi wn / 2) (pre-warped for the bilinear transform at
    fs = 2); bilinear z = (4 + s) / (4 - s): N zeros at z = 1, poles (4 + w0/p) / (4 - w0/p),
    gain 4^N / prod(4 - w0/p). The pole pair nearest the unit circle last and the gain in the
    first section, as scipy orders them; for an even order (the identification's default, 4)
    these are scipy's sections. For an odd order the real pole gets one zero at z = 1 and each
    pair two, where scipy's nearest-zero pairing may give a pair the zero at z = 0 that it pads
    with: the same filter in other sections (equal to round-off, tested)."""
    order = int(order)
    if order < 1:
        raise ValueError(f"Butterworth order = {order}: must be >= 1")
    if not 0.0 < wn < 1.0:
        raise ValueError(f"wn = {wn!r}: must be in (0, 1) (a fraction of Nyquist)")
    m = np.arange(-order + 1, order, 2)
    p = -np.exp(1j * math.pi * m / (2 * order))
    w0 = 4.0 * math.tan(math.pi * wn / 2.0)
    p_hp = w0 / p
    pz = (4.0 + p_hp) / (4.0 - p_hp)
    k = float(np.real(4.0 ** order / np.prod(4.0 - p_hp)))
    # one pole of each conjugate pair (upper half plane) and the real pole, if any
    reals = [complex(q) for q in pz if abs(q.imag) <= 100 * np.finfo(float).eps * abs(q)]
    pairs = [complex(q) for q in pz if q.imag > 100 * np.finfo(float).eps * abs(q)]
    poles = [(q, False) for q in pairs] + [(complex(q.real, 0.0), True) for q in reals]
    poles.sort(key=lambda e: abs(1.0 - abs(e[0])), reverse=True)  # the worst last
    sos = np.zeros((len(poles), 6))
    for i, (q, real) in enumerate(poles):
        if real:
            sos[i] = [1.0, -1.0, 0.0, 1.0, -q.real, 0.0]
        else:
            sos[i] = [1.0, -2.0, 1.0, 1.0, -2.0 * q.real, abs(q) ** 2]
    sos[0, :3] *= k
    return sos


def _sos_zi(sos: np.ndarray) -> np.ndarray:
    """Steady-state initial conditions of the cascade for a unit step input (scipy.signal.sosfilt_zi)."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s in range(sos.shape[0]):
        b, a = sos[s, :3], sos[s, 3:]
        # lfilter_zi: (I - A^T) zi = b[1:] - a[1:] b[0], A the companion matrix of a
        IminusA = np.eye(2) - np.array([[-a[1], 1.0], [-a[2], 0.0]])
        B = b[1:] - a[1:] * b[0]
        zi[s] = scale * np.linalg.solve(IminusA, B)
        scale *= b.sum() / a.sum()
    return zi


def _tbtrs(ab: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, int]:
    """x of the lower banded triangular system A x = rhs (LAPACK dtbtrs, A in band storage ab)."""
    x, info = _dtbtrs(ab, rhs[:, None], uplo="L")
    return np.asarray(x).ravel(), int(info)


def _sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """Cascade of second-order sections with initial states zi (direct form II transposed, as
    scipy's sosfilt), each section as the banded triangular system of its difference equation:
    y[n] + a1 y[n-1] + a2 y[n-2] = b0 x[n] + b1 x[n-1] + b2 x[n-2] + (zi0 at n = 0, zi1 at n = 1),
    solved by forward substitution in LAPACK (dtbtrs: the recursion itself, without pivoting,
    in compiled code; the per-sample Python loop cost 0.1 s per 6000 samples)."""
    y = np.asarray(x, dtype=float)
    n = y.shape[0]
    ab = np.empty((3, n))
    for s in range(sos.shape[0]):
        b0, b1, b2, _a0, a1, a2 = (float(v) for v in sos[s])
        rhs = b0 * y
        rhs[1:] += b1 * y[:-1]
        rhs[2:] += b2 * y[:-2]
        rhs[0] += zi[s, 0]
        if n > 1:
            rhs[1] += zi[s, 1]
        ab[0] = 1.0  # the diagonal, then the two sub-diagonals (LAPACK lower band storage)
        ab[1] = a1
        ab[2] = a2
        y, info = _tbtrs(ab, rhs)
        if info != 0:  # a unit diagonal cannot be singular; never silently wrong
            raise ValueError(f"sosfilt: banded solve failed (LAPACK info {info})")
    return y


def sosfiltfilt(sos: np.ndarray, x) -> np.ndarray:
    """Zero-phase filtering (power gain |H|^2 each way): odd extension by 3 (2 n + 1) samples
    at both ends (fewer zero coefficients), forward and backward passes started from the
    steady state of the first value."""
    x = np.asarray(x, dtype=float)
    ntaps = 2 * sos.shape[0] + 1
    ntaps -= min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    padlen = 3 * ntaps
    if x.shape[0] <= padlen:
        raise ValueError(f"the signal has {x.shape[0]} samples; sosfiltfilt needs more than {padlen}")
    ext = np.concatenate((2 * x[0] - x[padlen:0:-1], x, 2 * x[-1] - x[-2:-padlen - 2:-1]))
    zi = _sos_zi(sos)
    y = _sosfilt(sos, ext, zi * ext[0])
    y = _sosfilt(sos, y[::-1], zi * y[-1])[::-1]
    return y[padlen:-padlen]
