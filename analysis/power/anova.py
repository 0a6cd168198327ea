"""The tests ``analyze`` runs on one measure, vectorised over many simulated datasets (numpy).

A batch is an array ``Y`` of shape (K, N, T, S): K datasets, N participants, T tasks, S
strategies (cells task-major, as the design file's matrix ``r``). Each function returns one
value per dataset, so a thousand datasets cost a few array operations instead of a thousand
pingouin calls; ``tests/analysis/test_an_power_anova.py`` checks them equal to
``analysis.stats`` (pingouin) on random datasets: F, p, ε, p_GG, Holm-corrected p.

The repeated-measures F test of an effect with ``d`` degrees of freedom is computed from
orthonormal contrast scores z_i = C y_i of each participant's cell vector y_i (for the
interaction C is the Kronecker product of the factors' contrasts, as R, SPSS and pingouin):
F = (N ‖z̄‖² / d) / (Σ_i ‖z_i − z̄‖² / ((N − 1) d)), df = (d, (N − 1) d), and the
Greenhouse-Geisser ε = tr(M)² / (d · tr(M²)) with M the sample covariance of the z_i
(Greenhouse & Geisser 1959; pingouin's ``epsilon``). The paired t-test is t = d̄ / (s_d / √N)
on N − 1 df, two-sided; Holm's step-down adjustment is the running maximum of
(m − j + 1) p_(j), clipped at 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as sps


def contrasts(k: int) -> np.ndarray:
    """Orthonormal contrasts of ``k`` levels: shape (k − 1, k), rows orthonormal and ⟂ 1."""
    helmert = np.zeros((k - 1, k))
    for j in range(1, k):
        helmert[j - 1, :j] = 1.0
        helmert[j - 1, j] = -j
    return helmert / np.linalg.norm(helmert, axis=1, keepdims=True)


@dataclass
class FTest:
    """One repeated-measures F test per dataset: arrays of shape (K,)."""

    F: np.ndarray
    df1: float
    df2: float
    eps: np.ndarray
    p: np.ndarray
    p_gg: np.ndarray


def f_test(z: np.ndarray) -> FTest:
    """The repeated-measures F test from contrast scores ``z`` of shape (K, N, d)."""
    _, n, d = z.shape
    mean = z.mean(axis=1)
    dev = z - mean[:, None, :]
    M = np.einsum("kni,knj->kij", dev, dev) / (n - 1)
    trace = np.einsum("kii->k", M)
    ss_effect = n * np.einsum("ki,ki->k", mean, mean)
    ss_error = (n - 1) * trace
    df1, df2 = float(d), float((n - 1) * d)
    with np.errstate(divide="ignore", invalid="ignore"):
        F = (ss_effect / df1) / (ss_error / df2)
        eps = np.ones_like(F) if d == 1 else trace**2 / (d * np.einsum("kij,kij->k", M, M))
    return FTest(F, df1, df2, eps, sps.f.sf(F, df1, df2), sps.f.sf(F, df1 * eps, df2 * eps))


def two_way(Y: np.ndarray) -> dict[str, FTest]:
    """The two-way (strategy × task) repeated-measures ANOVA: "strategy", "task",
    "strategy:task"."""
    k, n, t, s = Y.shape
    y = Y.reshape(k, n, t * s)  # cell index = task * S + strategy (task-major)
    cs, ct = contrasts(s), contrasts(t)
    effects = {"strategy": np.kron(np.full((1, t), t ** -0.5), cs),
               "task": np.kron(ct, np.full((1, s), s ** -0.5)),
               "strategy:task": np.kron(ct, cs)}
    return {name: f_test(y @ C.T) for name, C in effects.items()}


def one_way(X: np.ndarray) -> FTest:
    """A one-way repeated-measures ANOVA of ``X`` (K, N, S) over its last axis."""
    return f_test(X @ contrasts(X.shape[-1]).T)


def paired_p(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Two-sided p of the paired t-test of a vs b along axis 1 (participants); shapes (K, N, ...).

    Where the differences are all zero (``np.allclose(a - b, 0)``) p = 1, as
    ``stats.paired_tests``.
    """
    diff = a - b
    n = diff.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = diff.mean(axis=1) / (diff.std(axis=1, ddof=1) / np.sqrt(n))
    p = 2 * sps.t.sf(np.abs(t), n - 1)
    return np.where(np.all(np.abs(diff) <= 1e-8, axis=1), 1.0, p)


def holm(p: np.ndarray) -> np.ndarray:
    """Holm-adjusted p-values over the last axis (one family per row)."""
    m = p.shape[-1]
    order = np.argsort(p, axis=-1, kind="stable")
    ranked = np.take_along_axis(p, order, axis=-1) * (m - np.arange(m))
    adjusted = np.minimum(np.maximum.accumulate(ranked, axis=-1), 1.0)
    out = np.empty_like(adjusted)
    np.put_along_axis(out, order, adjusted, axis=-1)
    return out


def pairwise(X: np.ndarray, pairs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Paired t-tests of the level pairs of ``X`` (K, N, ..., S) and their Holm correction
    within each family (the pairs at one index of the middle axes): p and p_holm of shape
    (K, ..., len(pairs))."""
    p = np.stack([paired_p(X[..., a], X[..., b]) for a, b in pairs], axis=-1)
    return p, holm(p)


@dataclass
class MeasureTests:
    """Everything ``stats.analyze_measure`` computes for one measure, per dataset."""

    anova: dict[str, FTest]
    #: one-way RM-ANOVA of strategy within each task, in task order
    simple: list[FTest]
    #: within each task: shape (K, T, P)
    p_within: np.ndarray
    p_holm_within: np.ndarray
    #: over the strategies' means across tasks: shape (K, P)
    p_marginal: np.ndarray
    p_holm_marginal: np.ndarray


def measure_tests(Y: np.ndarray, pairs: list[tuple[int, int]]) -> MeasureTests:
    """All tests of ``stats.analyze_measure`` on each dataset of ``Y`` (K, N, T, S), both
    branches (the decision rule picks which counts)."""
    p_w, ph_w = pairwise(Y, pairs)
    p_m, ph_m = pairwise(Y.mean(axis=2), pairs)
    return MeasureTests(anova=two_way(Y),
                        simple=[one_way(Y[:, :, t, :]) for t in range(Y.shape[2])],
                        p_within=p_w, p_holm_within=ph_w, p_marginal=p_m, p_holm_marginal=ph_m)
