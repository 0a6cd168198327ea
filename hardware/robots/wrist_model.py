"""The OpenWrist's rigid-body model, one copy: its parameters (``WristModel``, loadable from a
TOML file a lab writes) and its equations of record in plain NumPy. The twin integrates it and
the real robot's gravity compensation evaluates it, both through the compiled kernels of
``hardware._compiled`` (tested equal to the functions here).

The paper's Eq. 1, ẋ = F(x)x + G(x)(u_r + u_h), for this robot is the rigid-body equation

    M(q) q̈ + c(q, q̇) = τ + τ_g(q),      M(q) = Σ_k J_kᵀ I_k J_k + diag(J_m/η²)

- three links turning about the wrist centre, where the PS (x), FE (z after PS) and RU (y after
  FE) axes meet: link k's orientation R_k = R_x(q_PS) [R_z(q_FE) [R_y(q_RU)]], its angular
  Jacobian J_k has the world axes z_j = R_j e_j of the joints j ≤ k as columns;
- I_k: link k's inertia about the wrist centre in the world, R_k (I_c,k + m_k(|p_k|²E − p_k p_kᵀ))
  R_kᵀ (parallel axis), with the centre of mass p_k and the principal inertia I_c,k about it
  given in the link's frame;
- c(q, q̇): Coriolis and centrifugal torques, and τ_g(q) = Σ_k J_kᵀ (R_k m_k p_k × g) gravity's;
  both from Euler's equations about the fixed centre (``inverse_dynamics``, the Newton-Euler
  recursion of Siciliano et al., *Robotics*, 2009, §7.5, for a chain that only rotates).

Parameters and their sources: the link masses are the OpenWrist's (docs/design.md §4, mahilab/
OpenWrist ``OwParameters.hpp``) and so is the reflected rotor inertia J_m/η²; the centres of
mass and the inertias about them are assumptions, chosen so that the joint inertias fall in the
DESIGN's ranges (PS 0.005-0.011, FE 0.0014-0.0046, RU 0.0002-0.0005 kg·m²). A lab that has
identified its own device writes them in a TOML file (``WristModel.from_toml``)::

    # every key optional: what is left out keeps the OpenWrist's value
    gravity = 9.81            # m/s², along −z of the world (forearm axis horizontal)
    [PS]
    mass = 1.7927             # kg
    com = [0.0, 0.0, -0.05]   # m, in the link's frame
    inertia = [1.0e-3, 2.0e-3, 2.0e-3]   # kg·m², principal, about the centre of mass
    rotor = 0.0048            # kg·m², the motor's inertia seen at the joint (J_m/η²)
    [FE] ...
    [RU] ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, Field

from hardware.robots import owparams as ow
from lqrl import config
from lqrl.config import Refused, Table, shown
from lqrl.errors import InputError

LINKS = ow.JOINTS  # PS, FE, RU: link k is moved by joints 0..k
AXES = np.eye(3)[[0, 2, 1]]  # each joint's axis in its own link's frame: x, z, y

#: the ranges a wrist-sized device's parameters lie in, far beyond the OpenWrist's (checked by
#: ``WristFile``, the one place, for a lab's file and for a model made in code): kg, m, kg·m²,
#: kg·m², m/s²
BOUNDS = {"mass": 100.0, "com": 1.0, "inertia": 10.0, "rotor": 10.0, "gravity": 100.0}

#: the model as the compiled kernels take it (``lqrl.layouts``): each link's inertia about
#: the wrist centre in its frame (xx, yy, zz, xy, xz, yz), m·p, the rotor inertias, g
MODEL_PARAMS = np.dtype([("inertia", "f8", (3, 6)), ("mp", "f8", (3, 3)), ("rotor", "f8", (3,)),
                         ("gravity", "f8")])


def _openwrist_com():
    # assumed (see the module docstring): PS's motor below its axis, FE's mass along its y,
    # the RU handle out along x
    return ((0.0, 0.0, -0.05), (0.0, 0.03, 0.0), (0.045, 0.0, 0.0))


def _openwrist_inertia():
    # assumed principal inertias about each centre of mass (kg·m²)
    return ((1.0e-3, 2.0e-3, 2.0e-3), (1.5e-3, 1.0e-3, 1.2e-3), (2.0e-5, 5.0e-5, 5.0e-5))


def _three(*, minimum: float | None = None, limit: float) -> Any:
    """Three numbers (x, y, z), each within ±``limit`` (and >= ``minimum``)."""
    def check(value: list[float]) -> list[float]:
        if len(value) != 3:
            raise Refused(f"expected 3 numbers, got {len(value)}")
        if minimum is not None and min(value) < minimum:
            raise Refused(f"values must be >= {minimum:g}, got {shown(value)}")
        if max(abs(v) for v in value) > limit:
            raise Refused(f"values must be within ±{limit:g} (SI units), got {shown(value)}")
        return value
    return Annotated[list[float], AfterValidator(check)]


class LinkTable(Table):
    """[PS], [FE], [RU]: one link's parameters; a key left out keeps the OpenWrist's value."""

    mass: Annotated[float, Field(gt=0, le=BOUNDS["mass"])] = Field(None, description="kg")
    com: _three(limit=BOUNDS["com"]) = Field(None, description="m, the centre of mass in the "
                                             "link's frame")
    inertia: _three(minimum=0, limit=BOUNDS["inertia"]) = Field(
        None, description="kg·m², principal, about the centre of mass")
    rotor: Annotated[float, Field(ge=0, le=BOUNDS["rotor"])] = Field(
        None, description="kg·m², the motor's inertia seen at the joint (J_m/η²)")


class WristFile(Table):
    """A lab's wrist model (TOML, the module docstring's format): every key optional."""

    gravity: Annotated[float, Field(ge=0, le=BOUNDS["gravity"])] = Field(
        None, description="m/s², along −z of the world")
    PS: LinkTable = None
    FE: LinkTable = None
    RU: LinkTable = None


@dataclass(frozen=True)
class WristModel:
    """The wrist's rigid-body parameters, per link PS, FE, RU (SI units; see the module
    docstring for their sources). ``WristModel()`` is the OpenWrist's."""

    mass: tuple[float, float, float] = tuple(float(v) for v in ow.LINK_MASS)
    com: tuple = field(default_factory=_openwrist_com)
    inertia: tuple = field(default_factory=_openwrist_inertia)
    rotor: tuple[float, float, float] = tuple(float(v) for v in ow.REFLECTED_INERTIA)
    gravity: float = 9.81

    def __post_init__(self):
        """The parameters must be what a lab's file may hold (``WristFile``, the one place of
        the rules): one line of InputError naming the link and the parameter otherwise."""
        def plain(value):  # a NumPy number or array as the file would write it
            value = np.asarray(value).tolist() if isinstance(value, np.ndarray | np.generic) \
                else value
            return [plain(v) for v in value] if isinstance(value, list | tuple) else value

        try:
            per_link = {link: {key: plain(getattr(self, key))[k]
                               for key in ("mass", "com", "inertia", "rotor")}
                        for k, link in enumerate(LINKS)}
        except (TypeError, IndexError):
            raise InputError("wrist model: mass and rotor must be 3 numbers, com and inertia 3 "
                             "triples of numbers") from None
        config.check(WristFile, {"gravity": plain(self.gravity), **per_link}, "wrist model")

    @classmethod
    def of(cls, model: WristModel | str | Path | None) -> WristModel:
        """A robot's ``model=`` option: None (the OpenWrist's), a ``WristModel``, or the path
        of a lab's TOML file."""
        if model is None:
            return cls()
        return model if isinstance(model, WristModel) else cls.from_toml(model)

    @classmethod
    def from_toml(cls, path: str | Path) -> WristModel:
        """A lab's model from a TOML file (format in the module docstring): one line of
        InputError naming the file and the key for a missing file, bad TOML, an unknown key or
        a bad value."""
        file = config.load(WristFile, path, "wrist model")
        base = cls()
        per_link = {"mass": list(base.mass), "com": list(base.com),
                    "inertia": list(base.inertia), "rotor": list(base.rotor)}
        for k, link in enumerate(LINKS):
            table = getattr(file, link)
            for key in table.model_fields_set if table is not None else ():
                per_link[key][k] = getattr(table, key)
        return replace(base, gravity=base.gravity if file.gravity is None else file.gravity,
                       mass=tuple(per_link["mass"]), rotor=tuple(per_link["rotor"]),
                       com=tuple(tuple(c) for c in per_link["com"]),
                       inertia=tuple(tuple(i) for i in per_link["inertia"]))

    def inertia_about_centre(self) -> np.ndarray:
        """Each link's inertia about the wrist centre in its own frame, (3, 3, 3): the parallel
        axis theorem I = I_c + m (|p|² E − p pᵀ)."""
        out = np.empty((3, 3, 3))
        for k in range(3):
            p = np.asarray(self.com[k], dtype=float)
            out[k] = np.diag(self.inertia[k]) + self.mass[k] * (p @ p * np.eye(3) - np.outer(p, p))
        return out

    def params(self) -> np.ndarray:
        """The model as a flat float64 array of ``MODEL_PARAMS`` (what the kernels take)."""
        rec = np.zeros((), MODEL_PARAMS)
        ic = self.inertia_about_centre()
        rec["inertia"] = [[i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]] for i in ic]
        rec["mp"] = np.asarray(self.mass)[:, None] * np.asarray(self.com, dtype=float)
        rec["rotor"] = self.rotor
        rec["gravity"] = self.gravity
        return np.frombuffer(rec.tobytes(), dtype=np.float64).copy()


# --- the equations of record ----------------------------------------------------------------


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` about the unit ``axis`` (Rodrigues' formula)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def link_rotations(q) -> list[np.ndarray]:
    """R_k (world ← link k): R_1 = R_x(q_PS), R_2 = R_1 R_z(q_FE), R_3 = R_2 R_y(q_RU)."""
    out, r = [], np.eye(3)
    for k in range(3):
        r = r @ _rotation(AXES[k], float(q[k]))
        out.append(r)
    return out


def jacobians(q) -> list[np.ndarray]:
    """J_k, link k's angular velocity ω_k = J_k q̇ in the world: columns z_j = R_j e_j for the
    joints j ≤ k that move it, zero for the others."""
    rs = link_rotations(q)
    axes = np.column_stack([rs[j] @ AXES[j] for j in range(3)])
    return [np.where(np.arange(3) <= k, axes, 0.0) for k in range(3)]


def mass_matrix(model: WristModel, q) -> np.ndarray:
    """M(q) = Σ_k J_kᵀ (R_k I_k R_kᵀ) J_k + diag(J_m/η²), 3 × 3 (kg·m²)."""
    rs, js, ic = link_rotations(q), jacobians(q), model.inertia_about_centre()
    return sum(j.T @ r @ i @ r.T @ j for r, j, i in zip(rs, js, ic, strict=True)) + \
        np.diag(model.rotor)


def gravity_torque(model: WristModel, q) -> np.ndarray:
    """τ_g(q) = Σ_k J_kᵀ (R_k m_k p_k × g), g = (0, 0, −gravity) (N·m); the compensation that
    holds the robot still is −τ_g."""
    g = np.array([0.0, 0.0, -model.gravity])
    rs, js = link_rotations(q), jacobians(q)
    return sum(j.T @ np.cross(r @ (m * np.asarray(p)), g)
               for r, j, m, p in zip(rs, js, model.mass, model.com, strict=True))


def inverse_dynamics(model: WristModel, q, qd, qdd) -> np.ndarray:
    """τ = M(q) q̈ + c(q, q̇) − τ_g(q), by Euler's equations about the fixed wrist centre.

    For each link, in the world: ω_k = Σ_{j≤k} z_j q̇_j, ω̇_k = Σ_{j≤k} (z_j q̈_j + ω_{j−1} × z_j
    q̇_j), the moment it needs n_k = I_k ω̇_k + ω_k × I_k ω_k − R_k m_k p_k × g; joint j carries the
    links beyond it, τ_j = z_j · Σ_{k≥j} n_k, plus its rotor, J_m/η² q̈_j.
    """
    qd, qdd = np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float)
    g = np.array([0.0, 0.0, -model.gravity])
    rs, ic = link_rotations(q), model.inertia_about_centre()
    z = [rs[j] @ AXES[j] for j in range(3)]
    omega, alpha, moments = np.zeros(3), np.zeros(3), []
    for k in range(3):
        alpha = alpha + z[k] * qdd[k] + np.cross(omega, z[k] * qd[k])
        omega = omega + z[k] * qd[k]
        inertia = rs[k] @ ic[k] @ rs[k].T
        mp = rs[k] @ (model.mass[k] * np.asarray(model.com[k]))
        moments.append(inertia @ alpha + np.cross(omega, inertia @ omega) - np.cross(mp, g))
    return np.array([z[j] @ sum(moments[j:]) for j in range(3)]) + np.asarray(model.rotor) * qdd


def bias(model: WristModel, q, qd) -> np.ndarray:
    """τ_g(q) − c(q, q̇): the torque gravity and the motion itself put on the joints (N·m)."""
    return -inverse_dynamics(model, q, qd, np.zeros(3))


def potential_energy(model: WristModel, q) -> float:
    """Gravity's potential V(q) = −Σ_k (R_k m_k p_k)·g (J); τ_g = −∂V/∂q."""
    g = np.array([0.0, 0.0, -model.gravity])
    return -float(sum((r @ (m * np.asarray(p))) @ g
                      for r, m, p in zip(link_rotations(q), model.mass, model.com, strict=True)))
