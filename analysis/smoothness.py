"""Movement smoothness: the spectral arc length (SPARC) of a speed profile.

Balasubramanian, Melendez-Calderon, Roby-Brami & Burdet, "On the analysis of movement
smoothness", J NeuroEng Rehabil 2015 (the paper's ref. [6], Section 7.2). docs/design.md §4 has the
definition and the published check value.
"""

from __future__ import annotations

import math

import numpy as np


def sparc(speed, fs: float, padlevel: int = 4, fc: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of the speed profile ``speed`` sampled at ``fs`` Hz.

    The zero-padded magnitude spectrum (nfft = 2^(ceil(log2 N) + padlevel)) is normalised to its
    maximum and cut at ``fc``; within that band the contiguous range from the first to the last
    frequency whose magnitude reaches ``amp_th`` is kept, and SPARC is minus the arc length of
    that curve with frequency normalised by the range's width. Values near −1.4 are smooth (a
    Gaussian or minimum-jerk profile); less smooth movements are more negative.

    Parameters
    ----------
    speed : array_like, shape (N,)
        The speed profile (here ‖q̇‖, rad/s), uniformly sampled.
    fs : float
        Its sample rate, Hz.
    padlevel : int
        Zero padding: nfft = 2^(ceil(log2 N) + padlevel).
    fc : float
        The cut-off of the spectrum, Hz (Balasubramanian et al. 2015: 10 Hz).
    amp_th : float
        The amplitude threshold of the adaptive cut-off, of the spectrum's maximum.

    Returns
    -------
    float
        SPARC (dimensionless, ≤ 0); NaN for a speed profile that is zero everywhere (no
        movement: SPARC is undefined).
    """
    v = np.asarray(speed, dtype=float).ravel()
    if v.size < 2:
        raise ValueError(f"SPARC needs at least 2 speed samples, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError("SPARC needs finite speed samples (found NaN or inf)")
    if not fs > 0 or not fc > 0:
        raise ValueError(f"fs and fc must be > 0, got fs={fs}, fc={fc}")
    nfft = 2 ** (math.ceil(math.log2(v.size)) + int(padlevel))
    n_band = min(math.floor(fc * nfft / fs) + 1, nfft // 2 + 1)  # the bins with f <= fc
    mag, peak = _band_spectrum(v, nfft, n_band)
    if peak == 0.0:
        return math.nan
    f_sel = np.arange(n_band) * (fs / nfft)
    m_sel = mag / peak
    above = np.flatnonzero(m_sel >= amp_th)
    f_sel = f_sel[above[0] : above[-1] + 1]
    m_sel = m_sel[above[0] : above[-1] + 1]
    if f_sel.size < 2:
        return 0.0
    width = f_sel[-1] - f_sel[0]
    return float(-np.sum(np.sqrt((np.diff(f_sel) / width) ** 2 + np.diff(m_sel) ** 2)))


def _band_spectrum(v: np.ndarray, nfft: int, n_band: int) -> tuple[np.ndarray, float]:
    """|X_k| for k < n_band of the nfft-point DFT of ``v`` (zero-padded), and max_k |X_k|.

    A speed profile is non-negative, so the spectrum's maximum is at 0 Hz (|X_k| <= Σ v = X_0)
    and only the band below fc is needed: it is computed with Bluestein's chirp-z algorithm on
    numpy's FFT (three FFTs of about N + n_band points instead of one of nfft; the same
    values to rounding). Signals with negative samples, or a band too wide to gain, take the
    full FFT.
    """
    N = v.size
    size = 2 ** math.ceil(math.log2(N + n_band - 1))
    if v.min() < 0 or 2 * size >= nfft:
        mag = np.abs(np.fft.rfft(v, nfft))  # real input: the one-sided spectrum has every |X_k|
        return mag[:n_band], float(mag.max())
    # X_k = c_k Σ_n (v_n c_n) conj(c_{k-n}),  c_n = exp(-iπ n² / nfft); n² is reduced modulo
    # 2·nfft first (the chirp's period) so that the phases stay exact for long signals
    n = np.arange(max(N, n_band), dtype=np.int64)
    chirp = np.exp(-1j * np.pi * ((n * n) % (2 * nfft)) / nfft)
    a = np.zeros(size, dtype=complex)
    a[:N] = v * chirp[:N]
    b = np.zeros(size, dtype=complex)
    b[:n_band] = np.conj(chirp[:n_band])
    b[size - N + 1:] = np.conj(chirp[1:N][::-1])
    conv = np.fft.ifft(np.fft.fft(a) * np.fft.fft(b))[:n_band]
    return np.abs(conv), float(v.sum())  # |c_k| = 1
