"""The walk in continuous time, with its exact first and second time derivatives: what an IMU on the
head measures.

The walk (mine_o3d/scene/trajectory.py) is a closed form of time except in two places, which are given a
smooth continuation here that agrees with the walk where the walk is defined:

* the head angles are a damped oscillator stepped at the frame times, with state (θ, θ'): between frames
  t_i and t_i+1 each angle is the quintic in t that takes the state at both ends, with second derivatives
  at the frames chosen so that the pieces join C³ (angular acceleration and its rate are continuous; at
  the first and last frame the oscillator's mean acceleration −ω²θ − 2ζωθ'). At frame times angles and
  rates are the walk's (to rounding). The spline is solved over the whole walk at once: an angle between
  two frames depends, ever less, on frames farther away;
* the centreline's frame is sampled every ``tunnel.sample_spacing`` and linearly interpolated by the walk:
  here position and normal are cubic Hermite in the station, through the samples with their exact
  derivatives (dp/ds = T, and dN/ds = −(κ·N) T of a rotation-minimising frame), then T = p'/|p'| and N is
  made orthonormal to it (C¹ in space, continuous acceleration). They equal the samples at the samples; in
  between, the walk's chord lies within κ·Δs²/8 of this arc (0.2 mm for a 30 m bend radius at 0.25 m).

Everything else — station s = s0 + v t, the step bob and sway, the frames (T, N, B) to the camera rotation
R = R_base · R_y(−yaw) · R_x(pitch) · R_z(roll) — is differentiated exactly by carrying every quantity as a
jet (value, d/dt, d²/dt²): no finite differences anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import FrameSamples, readonly
from .trajectory import HeadNoise, head_states


@dataclass(frozen=True)
class Motion:
    """At times ``times`` (m,) s: world_from_camera (m, 4, 4); the camera centre's velocity and acceleration
    (m, 3), world, m/s and m/s²; its angular velocity and acceleration (m, 3) in the camera frame, rad/s and
    rad/s²."""

    times: np.ndarray
    world_from_camera: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray


# ---------------------------------------------------------------- jets: (value, d/dt, d²/dt²)
def _dot(u, v):
    return (np.einsum("ni,ni->n", u[0], v[0]), np.einsum("ni,ni->n", u[1], v[0]) + np.einsum("ni,ni->n", u[0], v[1]),
            np.einsum("ni,ni->n", u[2], v[0]) + 2 * np.einsum("ni,ni->n", u[1], v[1])
            + np.einsum("ni,ni->n", u[0], v[2]))


def _cross(u, v):
    return (np.cross(u[0], v[0]), np.cross(u[1], v[0]) + np.cross(u[0], v[1]),
            np.cross(u[2], v[0]) + 2 * np.cross(u[1], v[1]) + np.cross(u[0], v[2]))


def _scale(a, v):
    """Scalar jet ``a`` (n,) times vector jet ``v`` (n, 3)."""
    a0, a1, a2 = (x[:, None] for x in a)
    return a0 * v[0], a1 * v[0] + a0 * v[1], a2 * v[0] + 2 * a1 * v[1] + a0 * v[2]


def _add(*jets):
    return tuple(sum(j[k] for j in jets) for k in range(3))


def _unit(v):
    q = _dot(v, v)
    n0 = np.sqrt(q[0])
    n1 = q[1] / (2 * n0)
    n2 = (q[2] - 2 * n1 * n1) / (2 * n0)
    inv = (1 / n0, -n1 / n0**2, (2 * n1 * n1 - n0 * n2) / n0**3)
    return _scale(inv, v)


def _matmul(a, b):
    return a[0] @ b[0], a[1] @ b[0] + a[0] @ b[1], a[2] @ b[0] + 2 * a[1] @ b[1] + a[0] @ b[2]


_AXES = readonly(np.eye(3))


def _axis_rotation(axis: int, ang):
    """Jet of rot_x / rot_y / rot_z (mine_o3d.core.geometry) of angle jet ``ang`` (n,): R' = R K θ',
    R'' = R (K θ'' + K² θ'²), K = [e]×."""
    c, s = np.cos(ang[0]), np.sin(ang[0])
    i, j = [k for k in range(3) if k != axis]
    r = np.zeros((len(c), 3, 3))
    r[:, axis, axis] = 1.0
    sign = 1.0 if axis != 1 else -1.0  # rot_y's sine sits the other way round
    r[:, i, i], r[:, j, j], r[:, i, j], r[:, j, i] = c, c, -sign * s, sign * s
    k = np.cross(_AXES[axis], -np.eye(3))  # [e]×: k @ x = e × x
    k2 = k @ k
    return r, r @ k * ang[1][:, None, None], r @ (k * ang[2][:, None, None] + k2 * (ang[1] ** 2)[:, None, None])


# ---------------------------------------------------------------- Hermite pieces
def _hermite_inverse(order: int) -> np.ndarray:
    """The matrix taking [f(0), f'(0), …, f(1), f'(1), …] (derivatives up to ``order``) to the coefficients
    of the polynomial in w ∈ [0, 1] of degree 2·order + 1 that matches them."""
    deg = 2 * order + 1
    rows = []
    for w in (0.0, 1.0):
        for d in range(order + 1):
            rows.append([np.prod(range(k - d + 1, k + 1)) * w ** (k - d) if k >= d else 0.0 for k in range(deg + 1)])
    return readonly(np.linalg.inv(np.array(rows)))


_CUBIC, _QUINTIC = _hermite_inverse(1), _hermite_inverse(2)


def _poly(coef: np.ndarray, w: np.ndarray, h: float, derivatives: int) -> list[np.ndarray]:
    """Values and derivatives (per unit of the knot variable, knots ``h`` apart) of polynomials ``coef``
    (n, deg + 1, ...) in w (n,)."""
    out, c = [], coef
    for _ in range(derivatives + 1):
        powers = w[:, None] ** np.arange(c.shape[1])
        out.append(np.einsum("nk,nk...->n...", powers, c))
        c = c[:, 1:] * np.arange(1, c.shape[1]).reshape((1, -1) + (1,) * (c.ndim - 2)) / h
    return out


def _segment(knots: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval index and w ∈ [0, 1] of ``x`` between equally spaced ``knots``."""
    i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    return i, (x - knots[i]) / (knots[i + 1] - knots[i])


# ---------------------------------------------------------------- the walk
def _centreline(samples: FrameSamples, s: np.ndarray, speed: float):
    """Time jets of the smooth centreline's position p, tangent T, normal N and binormal B at stations ``s``."""
    i, w = _segment(samples.s, s)
    h = float(samples.s[1] - samples.s[0])
    dn = -np.einsum("ni,ni->n", samples.curvature, samples.normal)[:, None] * samples.tangent
    ends = np.stack([samples.position[i], h * samples.tangent[i], samples.position[i + 1],
                     h * samples.tangent[i + 1]], axis=1)
    p = _poly(np.einsum("kj,nj...->nk...", _CUBIC, ends), w, h, 3)
    ends = np.stack([samples.normal[i], h * dn[i], samples.normal[i + 1], h * dn[i + 1]], axis=1)
    nn = _poly(np.einsum("kj,nj...->nk...", _CUBIC, ends), w, h, 2)
    pos = (p[0], speed * p[1], speed**2 * p[2])
    tan = _unit((p[1], speed * p[2], speed**2 * p[3]))
    n_raw = (nn[0], speed * nn[1], speed**2 * nn[2])
    nrm = _unit(_add(n_raw, _scale(tuple(-x for x in _dot(n_raw, tan)), tan)))
    return pos, tan, nrm, _cross(tan, nrm)


def _knot_accelerations(st: np.ndarray, dt: float, ends: np.ndarray) -> np.ndarray:
    """(n, k) second derivatives at the knots that make the quintic pieces through the states ``st`` (n, k, 2)
    C³ (third derivatives equal on both sides of every inner knot), the first and last given (``ends``, (2, k)).
    With s = Δt²·θ'', continuity at knot i reads −s[i−1] + 6 s[i] − s[i+1] = 20 (θ[i−1] − 2θ[i] + θ[i+1])
    + 8 Δt (θ'[i−1] − θ'[i+1]): tridiagonal and diagonally dominant."""
    from scipy.linalg import solve_banded

    f, d = st[..., 0], dt * st[..., 1]
    n = len(st)
    s = np.empty(f.shape)
    s[0], s[-1] = dt * dt * ends[0], dt * dt * ends[1]
    if n > 2:
        rhs = 20 * (f[:-2] - 2 * f[1:-1] + f[2:]) + 8 * (d[:-2] - d[2:])
        rhs[0] += s[0]
        rhs[-1] += s[-1]
        bands = np.zeros((3, n - 2))
        bands[0, 1:], bands[1], bands[2, :-1] = -1.0, 6.0, -1.0
        s[1:-1] = solve_banded((1, 1), bands, rhs)
    return s / (dt * dt)


def _head_angles(tr, noise: HeadNoise, t: np.ndarray):
    """Jets (yaw, pitch, roll) at times ``t``: the C³ quintic spline through the oscillator's states at frame
    times, its second derivative at the first and last knot the oscillator's mean acceleration."""
    h, dt = tr.head, 1.0 / tr.fps
    omega, zeta = 2 * np.pi * h.natural_frequency_hz, h.damping
    n = tr.frames + 1  # one state past the last frame: row i depends on steps before i only
    st = head_states(noise, n, dt, np.radians([h.yaw_deg, h.pitch_deg, h.roll_deg]), omega, zeta)
    drift = -omega * omega * st[..., 0] - 2 * zeta * omega * st[..., 1]
    acc = _knot_accelerations(st, dt, drift[[0, -1]])
    i, w = _segment(np.arange(n) * dt, t)
    ends = np.stack([st[i, :, 0], dt * st[i, :, 1], dt * dt * acc[i], st[i + 1, :, 0], dt * st[i + 1, :, 1],
                     dt * dt * acc[i + 1]], axis=1)  # (m, 6, 3)
    return _poly(np.einsum("kj,nj...->nk...", _QUINTIC, ends), w, dt, 2)


def _steps(tr, t: np.ndarray):
    """Jets of the lateral and up offsets (step sway and bob)."""
    om = 2 * np.pi * tr.step.frequency_hz
    c, s = np.cos(om * t), np.sin(om * t)
    cs, ss = np.cos(om * t / 2), np.sin(om * t / 2)
    b, a = tr.step.bob_vertical_m, tr.step.bob_lateral_m
    up = (tr.eye_height + b * c, -b * om * s, -b * om * om * c)
    lateral = (tr.lateral_offset + a * ss, a * om / 2 * cs, -a * (om / 2) ** 2 * ss)
    return lateral, up


def _vee_skew(m: np.ndarray) -> np.ndarray:
    a = (m - np.swapaxes(m, 1, 2)) / 2
    return np.stack([a[:, 2, 1], a[:, 0, 2], a[:, 1, 0]], axis=1)


def motion(cfg_traj, samples: FrameSamples, noise: HeadNoise, times: np.ndarray) -> Motion:
    """The head camera's pose and exact derivatives at ``times`` (s, within the walk's frames) of the walk
    ``cfg_traj`` through ``samples`` with head noise ``noise`` (as mine_o3d.scene.trajectory.walk takes them)."""
    tr, t = cfg_traj, np.asarray(times, dtype=np.float64)
    pos, tan, nrm, bin_ = _centreline(samples, tr.start_station + tr.speed_mps * t, tr.speed_mps)
    lateral, up = _steps(tr, t)
    centre = _add(pos, _scale(lateral, nrm), _scale(up, bin_))
    base = tuple(np.stack([-nrm[k], -bin_[k], tan[k]], axis=-1) for k in range(3))  # camera_rotation(T, B)
    ang = _head_angles(tr, noise, t)
    rot = base
    for axis, column, sign in ((1, 0, -1.0), (0, 1, 1.0), (2, 2, 1.0)):  # R_y(−yaw) · R_x(pitch) · R_z(roll)
        rot = _matmul(rot, _axis_rotation(axis, tuple(sign * a[:, column] for a in ang)))
    poses = np.zeros((len(t), 4, 4))
    poses[:, :3, :3], poses[:, :3, 3], poses[:, 3, 3] = rot[0], centre[0], 1.0
    rt = np.swapaxes(rot[0], 1, 2)
    return Motion(t, poses, centre[1], centre[2], _vee_skew(rt @ rot[1]), _vee_skew(rt @ rot[2]))
