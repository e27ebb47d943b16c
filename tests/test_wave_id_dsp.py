"""The wave identification's numpy signal processing (fmus/mr_ekf/dsp.py) against
scipy.signal, which it replaces in the FMU (scipy.signal's import costs more than the rest
of the filter's start-up): the same results to round-off, for random signals, lengths,
segment sizes, cut-offs and filter orders."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from fmus.mr_ekf import dsp


def _sig(seed, n):
    g = np.random.default_rng(seed)
    t = np.arange(n)
    return 0.3 * g.standard_normal(n) + 0.01 * t + np.sin(0.05 * t) + 5.0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(2, 3000))
def test_detrend_linear_is_scipys(seed, n):
    x = _sig(seed, n)
    want = signal.detrend(x, type="linear")
    np.testing.assert_allclose(dsp.detrend_linear(x), want, rtol=0, atol=1e-12 * np.abs(x).max())


@pytest.mark.parametrize("n", [1, 2, 3, 16, 17, 255, 256, 1001])
def test_hann_is_scipys_periodic_window(n):
    np.testing.assert_allclose(dsp.hann(n), signal.get_window("hann", n), rtol=0, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(64, 4000), st.integers(16, 700), st.floats(0.5, 20.0))
def test_welch_is_scipys(seed, n, nperseg, fs):
    x = _sig(seed, n)
    nperseg = min(nperseg, n)
    f, g = dsp.welch(x, fs, nperseg, nperseg // 2)
    fw, gw = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2, detrend="constant",
                          return_onesided=True, scaling="density")
    np.testing.assert_allclose(f, fw, rtol=1e-15, atol=0)
    np.testing.assert_allclose(g, gw, rtol=1e-10, atol=1e-14 * gw.max())


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.floats(1e-3, 0.95))
def test_butterworth_highpass_sections_are_scipys(order, wn):
    want = signal.butter(order, wn, btype="highpass", output="sos")
    got = dsp.butter_highpass_sos(order, wn)
    assert got.shape == want.shape
    if order % 2 == 0:  # the same sections (odd orders: scipy may pair a pole with its padding zero)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    # the same filter: frequency response, and the output of scipy's own filtfilt
    _, h1 = signal.sosfreqz(got, worN=256)
    _, h2 = signal.sosfreqz(want, worN=256)
    np.testing.assert_allclose(h1, h2, rtol=0, atol=1e-9)
    x = _sig(order, 400)
    np.testing.assert_allclose(signal.sosfiltfilt(got, x), signal.sosfiltfilt(want, x), rtol=0, atol=1e-9 * 10)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 6), st.floats(2e-3, 0.5), st.integers(60, 2500))
def test_sosfiltfilt_is_scipys(seed, order, wn, n):
    x = _sig(seed, n)
    sos = signal.butter(order, wn, btype="highpass", output="sos")
    want = signal.sosfiltfilt(sos, x)
    np.testing.assert_allclose(dsp.sosfiltfilt(sos, x), want, rtol=0, atol=1e-9 * np.abs(x).max())
    np.testing.assert_allclose(dsp.sosfiltfilt(dsp.butter_highpass_sos(order, wn), x), want, rtol=0,
                               atol=1e-9 * np.abs(x).max())


def test_sosfiltfilt_refuses_a_signal_shorter_than_its_padding_as_scipy_does():
    sos = dsp.butter_highpass_sos(4, 0.1)
    with pytest.raises(ValueError):
        signal.sosfiltfilt(sos, np.ones(15))
    with pytest.raises(ValueError, match="15 samples"):
        dsp.sosfiltfilt(sos, np.ones(15))
    assert dsp.sosfiltfilt(sos, np.ones(16)).shape == (16,)


def test_the_identifications_filter_module_does_not_import_scipy_signal():
    """The point of dsp: loading the filter (and its identification) leaves scipy.signal out."""
    import subprocess
    import sys

    code = ("import sys; import fmus.mr_ekf.wave_id, fmus.mr_ekf.ekf, fmus.mr_ekf.fmu; "
            "print('scipy.signal' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
