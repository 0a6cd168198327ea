"""Movement smoothness: the spectral arc length (SPARC) of a speed profile.

Balasubramanian, Melendez-Calderon, Roby-Brami & Burdet, "On the analysis of movement
smoothness", J NeuroEng Rehabil 2015 (the paper's ref. [6], Section 7.2). DESIGN.md §4 has the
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

    Returns NaN for a speed profile that is zero everywhere (no movement: SPARC is undefined).
    """
    v = np.asarray(speed, dtype=float).ravel()
    if v.size < 2:
        raise ValueError(f"SPARC needs at least 2 speed samples, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError("SPARC needs finite speed samples (found NaN or inf)")
    if not fs > 0 or not fc > 0:
        raise ValueError(f"fs and fc must be > 0, got fs={fs}, fc={fc}")
    nfft = 2 ** (math.ceil(math.log2(v.size)) + int(padlevel))
    # the speed is real, so the one-sided spectrum holds every magnitude of the full FFT
    mag = np.abs(np.fft.rfft(v, nfft))
    peak = mag.max()
    if peak == 0.0:
        return math.nan
    freq = np.arange(mag.size) * (fs / nfft)
    band = freq <= fc
    f_sel, m_sel = freq[band], mag[band] / peak
    above = np.flatnonzero(m_sel >= amp_th)
    f_sel = f_sel[above[0] : above[-1] + 1]
    m_sel = m_sel[above[0] : above[-1] + 1]
    if f_sel.size < 2:
        return 0.0
    width = f_sel[-1] - f_sel[0]
    return float(-np.sum(np.sqrt((np.diff(f_sel) / width) ** 2 + np.diff(m_sel) ** 2)))
