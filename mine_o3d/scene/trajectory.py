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
from scipy.linalg import expm

from ..core.errors import ConfigError, GeometryError
from ..core.geometry import FrameSamples, camera_rotation, rot_x, rot_y, rot_z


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
    end_margin = 0.5
    if s[-1] > samples.length - end_margin:
        fit = int(np.floor((samples.length - end_margin - tr.start_station) / max(tr.speed_mps * dt, 1e-12))) + 1
        raise ConfigError(
            f"trajectory.frames: {n} frames at {tr.speed_mps} m/s and {tr.fps} fps walk past the end of the "
            f"{samples.length:.1f} m tunnel; use at most {max(fit, 0)} frames, a lower speed or a higher fps"
        )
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


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """(3, m) columns scaled to unit length (rows x, y, z: numpy runs over contiguous rows of m)."""
    return v / np.sqrt(np.einsum("im,im->m", v, v))


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty_like(a)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.subtract(a[j] * b[k], a[k] * b[j], out=out[i])
    return out


def _combine(cols: list, m: np.ndarray, k: int) -> np.ndarray | float:
    """Σ_j cols[j] · m[j, k] over m's non-zero entries (a mount is mostly zeros and ones): (3, n) rows, or 0."""
    acc = 0.0
    for j in range(3):
        if m[j, k] != 0.0:
            term = cols[j] if m[j, k] == 1.0 else -cols[j] if m[j, k] == -1.0 else cols[j] * m[j, k]
            acc = term if isinstance(acc, float) else acc + term
    return acc


def _runs(index: np.ndarray) -> list[tuple[slice, int]]:
    """The runs of equal values of ``index`` (m,): (slice, value) each."""
    cuts = [0, *(np.flatnonzero(np.diff(index)) + 1).tolist(), len(index)]
    return [(slice(a, b), int(index[a])) for a, b in zip(cuts[:-1], cuts[1:])]


def _poses_rows(tr, samples: FrameSamples, t: np.ndarray, ang: np.ndarray,
                camera_from: np.ndarray | None = None) -> np.ndarray:
    """(4, 4, m) world_from_camera (· ``camera_from``, a rigid (4, 4), when given) at times ``t`` (m,) with head
    angles ``ang`` (3, m), each entry a row over the times: the eye position and tunnel frame of
    :func:`_head_centres` (FrameSamples.frame_at's interpolation) and the rotation of :func:`_rotations`
    (equal to them to ~1e-14)."""
    s = np.minimum(np.maximum(tr.start_station + tr.speed_mps * t, 0.0), samples.length)
    i = np.searchsorted(samples.s, s, side="right") - 1
    np.minimum(np.maximum(i, 0, out=i), len(samples.s) - 2, out=i)
    f = np.empty((9, len(t)))
    for run, k in _runs(i):  # a few stretches between centreline samples: scalar ends, one lerp each
        lo = np.concatenate([samples.position[k], samples.tangent[k], samples.normal[k]])[:, None]
        hi = np.concatenate([samples.position[k + 1], samples.tangent[k + 1], samples.normal[k + 1]])[:, None]
        w = (s[run] - samples.s[k]) / (samples.s[k + 1] - samples.s[k])
        f[:, run] = lo + (hi - lo) * w
    tan, nrm = _unit_rows(f[3:6]), f[6:9]
    nrm = _unit_rows(nrm - np.einsum("im,im->m", nrm, tan) * tan)
    bin_ = _cross_rows(tan, nrm)
    half = np.sin(np.pi * tr.step.frequency_hz * t)  # sin(phase / 2); cos(phase) = 1 − 2 sin²(phase / 2)
    lateral = tr.lateral_offset + tr.step.bob_lateral_m * half
    up = tr.eye_height + tr.step.bob_vertical_m * (1.0 - 2.0 * half * half)
    position = f[0:3] + lateral * nrm + up * bin_
    cols = [-nrm, -bin_, tan]  # camera_rotation(tan, bin_): x = −N, y = −B, z = T (T, N, B orthonormal)
    cos, sin = np.cos(ang), np.sin(ang)
    for k, (i0, i1) in enumerate(((0, 2), (1, 2), (0, 1))):  # · rot_y(−yaw) · rot_x(pitch) · rot_z(roll)
        c, sn = cos[k], sin[k]  # (rot_y(−yaw) puts −sin(−yaw) = sin(yaw) where rot_x and rot_z put −sin)
        cols[i0], cols[i1] = cols[i0] * c + cols[i1] * sn, cols[i1] * c - cols[i0] * sn
    m = np.eye(4) if camera_from is None else camera_from
    out = np.zeros((4, 4, len(t)))
    for k in range(3):
        out[:3, k] = _combine(cols, m, k)
    out[:3, 3] = position + _combine(cols, m, 3)
    out[3, 3] = 1.0
    return out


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
        i = np.minimum(np.maximum(np.floor(t / self.dt).astype(np.int64), 0), self.frames - 2)
        out = np.empty((3, len(t)))
        for run, k in _runs(i):  # the frame intervals the times fall in: scalar coefficients, Horner's rule
            u, c = (t[run] - k * self.dt) / self.dt, self._coeffs[k][:, :, None]
            out[:, run] = ((c[:, 3] * u + c[:, 2]) * u + c[:, 1]) * u + c[:, 0]
        return out

    def world_from_camera(self, t: np.ndarray, camera_from: np.ndarray | None = None) -> np.ndarray:
        """(m, 4, 4) world_from_camera at times ``t`` (s) within [0, (frames − 1) / fps]; with ``camera_from``
        (4, 4), world_from_camera · camera_from (e.g. a LiDAR's mount). A view of a (4, 4, m) array: each
        entry's m values are contiguous."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return _poses_rows(self.tr, self.samples, t, self.head_angles(t), camera_from).transpose(2, 0, 1)
