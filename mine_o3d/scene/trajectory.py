"""Walking-head camera poses as functions of time.

A walker moves along the centreline at ``speed_mps`` from ``start_station``,
eyes at ``eye_height`` above the floor, ``lateral_offset`` left of the centre.
Steps add a vertical bob (once per step) and a lateral sway (once per stride,
two steps). Yaw, pitch and roll are each a damped oscillator driven by white
noise,

    dθ = θ' dt,   dθ' = (−ω² θ − 2ζω θ') dt + q dW,

stepped with its exact discretisation (x ← Φ x + w, Φ = exp(A Δt),
Cov w = P∞ − Φ P∞ Φᵀ), which is unconditionally stable: any ω Δt and ζ give
a bounded process whose stationary standard deviation is the configured angle.

The noise is a pure function of the seed and the time step: step i of
oscillator j draws from block i // NOISE_BLOCK of its own generator
(:class:`HeadNoise`), and the walk is integrated forward from t = 0, so the
pose at time t depends on the config, the seed and t only. A longer walk
extends a shorter one frame for frame; only the check that the walk stays
inside the tunnel looks at the number of frames.

Angles act in the camera frame (OpenCV: x right, y down, z forward):
positive yaw turns left, positive pitch looks up, positive roll turns the
image clockwise. Poses are world_from_camera.

Between frames (:class:`WalkClock`, the pose at any time, for a sweeping
LiDAR): the eye position and the tunnel frame are the same functions of time,
and the head angles follow the cubic Hermite curve through the oscillators'
states (θ, θ') at the frames either side, so the pose is C¹ in time and is the
walk's at every frame time.

Velocities (``walk(..., velocities=True)``, for motion blur): the camera's
linear velocity (world, m/s) and angular velocity (camera frame, rad/s) at
each frame time, by central differences over ±1 ms of the walk itself: the
stations, bob and sway are functions of time, and the head angles move at the
rates the oscillators carry in their state (θ').
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy.linalg import expm

from ..core.errors import ConfigError, GeometryError
from ..core.geometry import FrameSamples, camera_rotation, rot_x, rot_y, rot_z
from ..core.jit import JIT


@dataclass(frozen=True)
class Trajectory:
    """times (n,) seconds; stations (n,) metres; world_from_camera (n, 4, 4);
    with velocities: velocity (n, 3) world m/s and angular_velocity (n, 3)
    rad/s in the camera frame, else None."""

    times: np.ndarray
    stations: np.ndarray
    world_from_camera: np.ndarray
    velocity: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None


def oscillator_transition(omega: float, zeta: float, dt: float, std: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact one-step transition Φ (2, 2) and noise factor L (2, 2), L Lᵀ = Cov w,
    of the stationary damped oscillator with angle standard deviation ``std``."""
    a = np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]])
    phi = expm(a * dt)
    phi[~np.isfinite(phi)] = 0.0
    p_inf = np.diag([std * std, (omega * std) ** 2])
    q = p_inf - phi @ p_inf @ phi.T
    q = (q + q.T) / 2
    w, v = np.linalg.eigh(q)
    noise_factor = v * np.sqrt(np.clip(w, 0.0, None))
    return phi, noise_factor


NOISE_BLOCK = 256  # time steps of head noise per generator


class HeadNoise:
    """Standard normal draws of the head's oscillators, keyed by oscillator and
    time step only. Oscillator ``j`` starts from the 2 draws of generator
    ``(*key, j, 0)``; its steps ``b·NOISE_BLOCK … (b + 1)·NOISE_BLOCK − 1`` take
    theirs from generator ``(*key, j, 1 + b)`` (``SeedSequence(seed,
    spawn_key=…)``). So no draw depends on how many steps are asked for, nor on
    the other oscillators (an angle set to 0 draws nothing)."""

    def __init__(self, seed: int, *key: int):
        self.seed, self.key = int(seed), tuple(int(k) for k in key)

    def _rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(*self.key, *key)))

    def initial(self, j: int) -> np.ndarray:
        """(2,) draws for oscillator ``j``'s state at t = 0."""
        return self._rng(j, 0).standard_normal(2)

    def steps(self, j: int, n: int) -> np.ndarray:
        """(n, 2) draws for oscillator ``j``'s first ``n`` steps."""
        blocks = [self._rng(j, 1 + b).standard_normal((NOISE_BLOCK, 2)) for b in range(-(-n // NOISE_BLOCK))]
        return np.concatenate(blocks)[:n] if blocks else np.zeros((0, 2))


def head_states(noise: HeadNoise, n: int, dt: float, std: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """(n, k, 2) states (angle, angular rate) of k independent processes with standard
    deviations ``std`` (k,), started from the stationary distribution; process j draws
    ``noise``'s oscillator j. Row i depends on the draws of steps 0 … i − 1 only: a
    prefix of a longer run."""
    std = np.asarray(std, dtype=np.float64)
    out = np.zeros((n, len(std), 2))
    for j, sd in enumerate(std):
        if sd == 0:
            continue
        phi, noise_factor = oscillator_transition(omega, zeta, dt, sd)
        x = np.array([sd, omega * sd]) * noise.initial(j)
        w = noise.steps(j, n)
        for i in range(n):
            out[i, j] = x
            x = phi @ x + noise_factor @ w[i]
    return out


def head_angles(noise: HeadNoise, n: int, dt: float, std: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    """(n, k) angles of :func:`head_states`."""
    return head_states(noise, n, dt, std, omega, zeta)[..., 0]


def _head_centres(tr, samples: FrameSamples, t: np.ndarray):
    """Eye positions (n, 3) at times ``t`` (n,), the tunnel's T and B there, and the lateral and up offsets."""
    s = tr.start_station + tr.speed_mps * t
    pos, tan, nrm, bin_ = samples.frame_at(s)
    phase = 2 * np.pi * tr.step.frequency_hz * t
    bob = tr.step.bob_vertical_m * np.cos(phase)
    sway = tr.step.bob_lateral_m * np.sin(phase / 2)
    lateral = tr.lateral_offset + sway
    up = tr.eye_height + bob
    return pos + lateral[:, None] * nrm + up[:, None] * bin_, tan, bin_, lateral, up


def _rotations(tan: np.ndarray, bin_: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """(n, 3, 3) world_from_camera rotations from the tunnel frame and (n, 3) yaw, pitch, roll."""
    out = np.empty((len(ang), 3, 3))
    for i in range(len(ang)):
        out[i] = camera_rotation(tan[i], bin_[i]) @ rot_y(-ang[i, 0]) @ rot_x(ang[i, 1]) @ rot_z(ang[i, 2])
    return out


def _velocities(tr, samples: FrameSamples, t: np.ndarray, states: np.ndarray, h: float = 1e-3):
    """(n, 3) world velocity (m/s) and (n, 3) camera-frame angular velocity (rad/s) at times ``t``."""
    from scipy.spatial.transform import Rotation

    ang, rate = states[..., 0], states[..., 1]
    lo, hi = _head_centres(tr, samples, t - h), _head_centres(tr, samples, t + h)
    velocity = (hi[0] - lo[0]) / (2 * h)
    r_lo, r_hi = _rotations(lo[1], lo[2], ang - h * rate), _rotations(hi[1], hi[2], ang + h * rate)
    step = np.einsum("nji,njk->nik", r_lo, r_hi)  # camera(t − h) from camera(t + h)
    return velocity, Rotation.from_matrix(step).as_rotvec() / (2 * h)


def check_walk_fits(tr, length: float, frames: int | None = None) -> None:
    """A walk of ``frames`` (default: the config's) frames must end half a metre before the end of a tunnel of
    ``length`` m (the scene build asks first, before the rock and the equipment are made)."""
    n = tr.frames if frames is None else frames
    dt, end_margin = 1.0 / tr.fps, 0.5
    if tr.start_station + tr.speed_mps * ((n - 1) * dt) > length - end_margin:
        fit = int(np.floor((length - end_margin - tr.start_station) / max(tr.speed_mps * dt, 1e-12))) + 1
        raise ConfigError(
            f"trajectory.frames: {n} frames at {tr.speed_mps} m/s and {tr.fps} fps walk past the end of the "
            f"{length:.1f} m tunnel; use at most {max(fit, 0)} frames, a lower speed or a higher fps"
        )


def walk(cfg_traj, samples: FrameSamples, profile, noise: HeadNoise, frames: int | None = None,
         velocities: bool = False) -> Trajectory:
    """Poses for ``frames`` (default: the config's) frames of the walk; frame i is the
    same for any number of frames above i. With ``velocities``, the camera's
    velocities at each frame time too."""
    tr = cfg_traj
    n = tr.frames if frames is None else frames
    dt = 1.0 / tr.fps
    t = np.arange(n) * dt
    s = tr.start_station + tr.speed_mps * t
    check_walk_fits(tr, samples.length, n)
    centre, tan, bin_, lateral, up = _head_centres(tr, samples, t)
    if not np.all(profile.contains(lateral, up, margin=0.05)):
        raise GeometryError(
            "trajectory: the head leaves the tunnel opening; lower trajectory.eye_height or trajectory.lateral_offset"
        )
    h = tr.head
    std = np.radians([h.yaw_deg, h.pitch_deg, h.roll_deg])
    states = head_states(noise, n, dt, std, 2 * np.pi * h.natural_frequency_hz, h.damping)
    poses = np.zeros((n, 4, 4))
    poses[:, :3, :3] = _rotations(tan, bin_, states[..., 0])
    poses[:, :3, 3] = centre
    poses[:, 3, 3] = 1.0
    if not np.all(np.isfinite(poses)):
        raise GeometryError("trajectory: a pose came out non-finite; please report this config")
    if not velocities:
        return Trajectory(times=t, stations=s, world_from_camera=poses)
    v, w = _velocities(tr, samples, t, states)
    return Trajectory(times=t, stations=s, world_from_camera=poses, velocity=v, angular_velocity=w)


@njit(parallel=True, **JIT)
def _pose_kernel(t, ang, stations, ends, walker, m, out):
    """``out`` (4, 4, m) world_from_camera · ``m`` at times ``t`` (m,) with head angles ``ang`` (3, m), each
    time in scalars (the times in parallel): the eye position and tunnel frame of :func:`_head_centres`
    (FrameSamples.frame_at's interpolation) and the rotation of :func:`_rotations`, equal to them to ~1e-14.
    The centreline frame is interpolated between the samples (``stations``; ``ends``: position, tangent,
    normal) either side of the station (tangent unit, normal made orthogonal to it and unit, binormal T × N),
    the eye is at the lateral sway and the vertical bob from it (``walker``: the walk's scalars), and the
    camera axes (x = −N, y = −B, z = T) are turned by rot_y(−yaw) · rot_x(pitch) · rot_z(roll)."""
    s0, speed, length, step_w = walker[0], walker[1], walker[2], walker[3]
    lat0, lat_bob, up0, up_bob = walker[4], walker[5], walker[6], walker[7]
    last = stations.shape[0] - 2
    for n in prange(t.shape[0]):
        s = min(max(s0 + speed * t[n], 0.0), length)
        i = min(max(np.searchsorted(stations, s, side="right") - 1, 0), last)
        w = (s - stations[i]) / (stations[i + 1] - stations[i])
        lo, hi = ends[i], ends[i + 1]
        t0, t1, t2 = lo[3] + (hi[3] - lo[3]) * w, lo[4] + (hi[4] - lo[4]) * w, lo[5] + (hi[5] - lo[5]) * w
        n0, n1, n2 = lo[6] + (hi[6] - lo[6]) * w, lo[7] + (hi[7] - lo[7]) * w, lo[8] + (hi[8] - lo[8]) * w
        norm = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        t0, t1, t2 = t0 / norm, t1 / norm, t2 / norm
        d = n0 * t0 + n1 * t1 + n2 * t2
        n0, n1, n2 = n0 - d * t0, n1 - d * t1, n2 - d * t2
        norm = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / norm, n1 / norm, n2 / norm
        b0, b1, b2 = t1 * n2 - t2 * n1, t2 * n0 - t0 * n2, t0 * n1 - t1 * n0
        half = np.sin(step_w * t[n])  # sin(phase / 2); cos(phase) = 1 − 2 sin²(phase / 2)
        lateral, up = lat0 + lat_bob * half, up0 + up_bob * (1.0 - 2.0 * half * half)
        pos = (lo[0] + (hi[0] - lo[0]) * w + lateral * n0 + up * b0,
               lo[1] + (hi[1] - lo[1]) * w + lateral * n1 + up * b1,
               lo[2] + (hi[2] - lo[2]) * w + lateral * n2 + up * b2)
        # the camera's axes x = −N, y = −B, z = T, turned: rot_y(−yaw) (sin(yaw) where the others put −sin),
        # rot_x(pitch), rot_z(roll)
        x1, z1 = _turn((-n0, -n1, -n2), (t0, t1, t2), ang[0, n])
        y2, z2 = _turn((-b0, -b1, -b2), z1, ang[1, n])
        x3, y3 = _turn(x1, y2, ang[2, n])
        for r in range(3):
            for k in range(3):
                out[r, k, n] = _mount_sum(x3[r], y3[r], z2[r], m, k)
            out[r, 3, n] = pos[r] + _mount_sum(x3[r], y3[r], z2[r], m, 3)
        out[3, 0, n], out[3, 1, n], out[3, 2, n], out[3, 3, n] = 0.0, 0.0, 0.0, 1.0


@njit(**JIT)
def _turn(a, b, angle):
    """Axes a, b (3-tuples) after a turn by ``angle`` in their plane: a·cos + b·sin, b·cos − a·sin."""
    c, sn = np.cos(angle), np.sin(angle)
    return ((a[0] * c + b[0] * sn, a[1] * c + b[1] * sn, a[2] * c + b[2] * sn),
            (b[0] * c - a[0] * sn, b[1] * c - a[1] * sn, b[2] * c - a[2] * sn))


@njit(**JIT)
def _hermite(t, dt, coeffs, out):
    """Head angles (3, m) at times ``t``: on frame interval k = ⌊t / dt⌋ (clipped to the walk's), the cubic
    ``coeffs[k]`` (3, 4) in u = (t − k·dt) / dt by Horner's rule."""
    last = coeffs.shape[0] - 1
    for n in range(t.shape[0]):
        k = min(max(int(np.floor(t[n] / dt)), 0), last)
        u = (t[n] - k * dt) / dt
        for a in range(3):
            c = coeffs[k, a]
            out[a, n] = ((c[3] * u + c[2]) * u + c[1]) * u + c[0]


@njit(inline="always", **JIT)
def _mount_sum(c0, c1, c2, m, k):
    """Σ_j c_j · m[j, k] over m's non-zero entries in order (a mount is mostly zeros and ones)."""
    acc, first = 0.0, True
    for j in range(3):
        cj = c0 if j == 0 else c1 if j == 1 else c2
        if m[j, k] != 0.0:
            term = cj if m[j, k] == 1.0 else -cj if m[j, k] == -1.0 else cj * m[j, k]
            acc = term if first else acc + term
            first = False
    return acc


class WalkClock:
    """The walk as a function of time: ``world_from_camera(t)`` at any times within its frames' span.

    The eye position and the tunnel frame are those of :func:`walk` at time t (they are functions of time);
    the head angles, which the oscillators define at frame times, follow between frames i and i + 1 the cubic
    Hermite curve through the angle and angular rate (θ, θ') of both: C¹, the walk's own pose at every frame
    time (to ~1e-14) and its rates there."""

    def __init__(self, cfg_traj, samples: FrameSamples, noise: HeadNoise, frames: int | None = None):
        tr = self.tr = cfg_traj
        self.samples, self.dt = samples, 1.0 / tr.fps
        self.frames = tr.frames if frames is None else frames
        h = tr.head
        std = np.radians([h.yaw_deg, h.pitch_deg, h.roll_deg])
        self.states = head_states(noise, self.frames, self.dt, std, 2 * np.pi * h.natural_frequency_hz, h.damping)
        a, b = self.states[:-1], self.states[1:]  # (frames − 1, 3, 2): each interval's two ends
        da, db = self.dt * a[..., 1], self.dt * b[..., 1]
        # angle = c0 + c1 u + c2 u² + c3 u³ on u = (t − t_i) / dt ∈ [0, 1]: the Hermite curve, in powers of u
        self._stations = np.ascontiguousarray(samples.s, dtype=np.float64)
        self._ends = np.ascontiguousarray(np.concatenate([samples.position, samples.tangent, samples.normal], 1),
                                          dtype=np.float64)  # (samples, 9): each sample's frame
        self._walker = np.array([tr.start_station, tr.speed_mps, samples.length, np.pi * tr.step.frequency_hz,
                                 tr.lateral_offset, tr.step.bob_lateral_m, tr.eye_height, tr.step.bob_vertical_m])
        self._coeffs = np.stack([a[..., 0], da, 3 * (b[..., 0] - a[..., 0]) - 2 * da - db,
                                 2 * (a[..., 0] - b[..., 0]) + da + db], -1)

    def stations(self, t: np.ndarray) -> np.ndarray:
        """Stations (m) of the walker at times ``t`` (s)."""
        return self.tr.start_station + self.tr.speed_mps * np.asarray(t, dtype=np.float64)

    def head_angles(self, t: np.ndarray) -> np.ndarray:
        """(3, m) yaw, pitch, roll (radians) at times ``t`` (m,) s, Hermite between the frames either side."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if self.frames == 1:
            return np.repeat(self.states[0, :, :1], len(t), axis=1)
        out = np.empty((3, len(t)))
        _hermite(t, self.dt, self._coeffs, out)
        return out

    def world_from_camera(self, t: np.ndarray, camera_from: np.ndarray | None = None) -> np.ndarray:
        """(m, 4, 4) world_from_camera at times ``t`` (s) within [0, (frames − 1) / fps]; with ``camera_from``
        (4, 4), world_from_camera · camera_from (e.g. a LiDAR's mount). A view of a (4, 4, m) array: each
        entry's m values are contiguous."""
        t = np.ascontiguousarray(np.atleast_1d(np.asarray(t, dtype=np.float64)))
        out = np.empty((4, 4, len(t)))
        m = np.eye(4) if camera_from is None else np.ascontiguousarray(camera_from, dtype=np.float64)
        _pose_kernel(t, self.head_angles(t), self._stations, self._ends, self._walker, m, out)
        return out.transpose(2, 0, 1)
