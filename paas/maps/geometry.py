"""Road reference-line geometry (ASAM OpenDRIVE 1.6, chapter 7 "Geometry").

A road's ``<planView>`` is a sequence of primitives, each starting at road
coordinate ``s`` at map pose ``(x, y, hdg)`` and running ``length`` metres:
``<line>``, ``<arc>``, ``<spiral>`` (clothoid), ``<poly3>`` (cubic polynomial,
deprecated but still found) and ``<paramPoly3>`` (parametric cubic).

Every primitive evaluates in its *local* frame (origin at its start, u axis
along its start heading) and is then rotated into the map frame.  All
evaluation is vectorised over arrays of ``ds`` (distance from the primitive's
start), returning position, heading and curvature; curvature is needed to
get exact headings of laterally offset lane centrelines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.special import fresnel

# Below this total heading change from the linear-curvature term a spiral is
# evaluated as an arc: the Fresnel form divides by sqrt(|dk/ds|).
_SPIRAL_AS_ARC_EPS = 1e-12
# Below this curvature an arc is evaluated as a line (avoids 1/k).
_ARC_AS_LINE_EPS = 1e-12


class RefSamples(NamedTuple):
    """Reference-line samples: map position, heading (rad, wrapped to (-pi, pi]) and curvature (1/m)."""

    x: np.ndarray
    y: np.ndarray
    hdg: np.ndarray
    curvature: np.ndarray


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi]."""
    if isinstance(angle, float | int):  # one number: Python's float % is numpy's mod (the same bits), ~20x faster
        return math.pi - (math.pi - float(angle)) % (2.0 * math.pi)
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


@dataclass(frozen=True, eq=False)
class Geometry:
    """Common part of every planView primitive (``<planView><geometry>``)."""

    s: float
    x: float
    y: float
    hdg: float
    length: float

    def local(self, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, heading, curvature) in the primitive's local frame at ``ds``."""
        raise NotImplementedError

    def evaluate(self, ds: np.ndarray) -> RefSamples:
        """Map-frame samples at distances ``ds`` from the primitive's start."""
        ds = np.asarray(ds, dtype=float)
        u, v, theta, kappa = self.local(ds)
        c, s = math.cos(self.hdg), math.sin(self.hdg)
        return RefSamples(
            self.x + c * u - s * v,
            self.y + s * u + c * v,
            wrap_angle(self.hdg + theta),
            np.broadcast_to(kappa, ds.shape).astype(float),
        )


@dataclass(frozen=True, eq=False)
class Line(Geometry):
    """Straight line, ``<line>``."""

    def local(self, ds):
        zero = np.zeros_like(ds)
        return ds, zero, zero, zero


@dataclass(frozen=True, eq=False)
class Arc(Geometry):
    """Arc of constant curvature, ``<arc>``; positive curvature turns left."""

    curvature: float

    def local(self, ds):
        k = self.curvature
        if abs(k) < _ARC_AS_LINE_EPS:
            zero = np.zeros_like(ds)
            return ds, zero, zero, zero + k
        theta = k * ds
        return np.sin(theta) / k, (1.0 - np.cos(theta)) / k, theta, np.full_like(ds, k)


@dataclass(frozen=True, eq=False)
class Spiral(Geometry):
    """Clothoid, ``<spiral>``: curvature varies linearly from ``curv_start`` to ``curv_end``.

    With c = (k1 - k0) / L the heading is theta(ds) = k0 ds + c ds^2 / 2.
    Completing the square, theta = phi0 + (c/2)(ds + k0/c)^2 with
    phi0 = -k0^2 / (2c); substituting (ds + k0/c) = t sqrt(pi/|c|) turns the
    position integrals into Fresnel integrals C(t), S(t) (scipy.special.fresnel).
    This handles either sign of either curvature, and a start curvature of
    zero, without special cases; only c ~ 0 (an arc) is special-cased.
    """

    curv_start: float
    curv_end: float

    def local(self, ds):
        k0 = self.curv_start
        c = (self.curv_end - k0) / self.length if self.length > 0 else 0.0
        theta = k0 * ds + 0.5 * c * ds * ds
        kappa = k0 + c * ds
        if abs(c) * self.length * self.length < _SPIRAL_AS_ARC_EPS:
            u, v, _, _ = Arc(0.0, 0.0, 0.0, 0.0, self.length, k0).local(ds)
            return u, v, theta, kappa
        sigma = 1.0 if c > 0 else -1.0
        scale = math.sqrt(abs(c) / math.pi)  # t per metre
        u0 = k0 / c
        phi0 = -k0 * k0 / (2.0 * c)
        s_t, c_t = fresnel((ds + u0) * scale)
        s_0, c_0 = fresnel(u0 * scale)
        d_c, d_s = c_t - c_0, s_t - s_0
        cos0, sin0 = math.cos(phi0), math.sin(phi0)
        u = (cos0 * d_c - sigma * sin0 * d_s) / scale
        v = (sin0 * d_c + sigma * cos0 * d_s) / scale
        return u, v, theta, kappa


@dataclass(frozen=True, eq=False)
class Poly3(Geometry):
    """Cubic polynomial v(u) = a + b u + c u^2 + d u^3 in the local frame, ``<poly3>``.

    ``ds`` is arc length along the curve, so u is found by inverting a
    cumulative arc-length table (trapezoid rule on sqrt(1 + v'(u)^2)).
    """

    a: float
    b: float
    c: float
    d: float
    _u_table: np.ndarray = field(init=False, repr=False)
    _s_table: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Arc length >= u, so u in [0, length] covers the whole primitive.
        n = max(65, int(self.length / 0.05) + 1)
        u = np.linspace(0.0, max(self.length, 1e-9), n)
        speed = np.sqrt(1.0 + self._dv(u) ** 2)
        arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))))
        object.__setattr__(self, "_u_table", u)
        object.__setattr__(self, "_s_table", arc)

    def _dv(self, u):
        return self.b + 2.0 * self.c * u + 3.0 * self.d * u * u

    def u_at(self, ds: np.ndarray) -> np.ndarray:
        """Local u coordinate at arc length ``ds``."""
        return np.interp(ds, self._s_table, self._u_table)

    def local(self, ds):
        u = self.u_at(ds)
        v = self.a + u * (self.b + u * (self.c + u * self.d))
        dv = self._dv(u)
        ddv = 2.0 * self.c + 6.0 * self.d * u
        return u, v, np.arctan(dv), ddv / (1.0 + dv * dv) ** 1.5


@dataclass(frozen=True, eq=False)
class ParamPoly3(Geometry):
    """Parametric cubic u(p), v(p) in the local frame, ``<paramPoly3>``.

    ``p_range="arcLength"``: p runs over [0, length] and p = ds;
    ``p_range="normalized"``: p runs over [0, 1] and p = ds / length.
    As the standard prescribes, p is mapped linearly from ds (it is not
    re-parameterised by true arc length).
    """

    au: float
    bu: float
    cu: float
    du: float
    av: float
    bv: float
    cv: float
    dv: float
    p_range: str = "normalized"

    def local(self, ds):
        p = ds / self.length if self.p_range == "normalized" and self.length > 0 else ds
        u = self.au + p * (self.bu + p * (self.cu + p * self.du))
        v = self.av + p * (self.bv + p * (self.cv + p * self.dv))
        du = self.bu + p * (2.0 * self.cu + 3.0 * self.du * p)
        dv = self.bv + p * (2.0 * self.cv + 3.0 * self.dv * p)
        ddu = 2.0 * self.cu + 6.0 * self.du * p
        ddv = 2.0 * self.cv + 6.0 * self.dv * p
        norm = np.maximum(du * du + dv * dv, 1e-18)
        return u, v, np.arctan2(dv, du), (du * ddv - dv * ddu) / norm**1.5


@dataclass(frozen=True, eq=False)
class ReferenceLine:
    """A road's reference line: its planView primitives ordered by ``s`` (``<planView>``)."""

    geometries: tuple[Geometry, ...]
    _starts: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.geometries:
            raise ValueError("a reference line needs at least one geometry")
        object.__setattr__(self, "_starts", np.array([g.s for g in self.geometries], dtype=float))

    @property
    def length(self) -> float:
        """Planned length: end of the last primitive."""
        last = self.geometries[-1]
        return last.s + last.length

    def evaluate(self, s: np.ndarray | float) -> RefSamples:
        """Vectorised (x, y, hdg, curvature) at road coordinates ``s``.

        Each s is evaluated with the last primitive starting at or before it;
        values outside [0, length] extrapolate the first/last primitive.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        idx = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.geometries) - 1)
        out = [np.empty_like(s) for _ in range(4)]
        for gi in np.unique(idx):
            sel = idx == gi
            geom = self.geometries[gi]
            for arr, values in zip(out, geom.evaluate(s[sel] - geom.s), strict=True):
                arr[sel] = values
        return RefSamples(*out)

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, hdg) at a single s."""
        x, y, hdg, _ = self.evaluate(s)
        return float(x[0]), float(y[0]), float(hdg[0])
