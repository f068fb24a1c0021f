"""The equations of motion of both sled models, and the integrators that step them.

A. Lateral/yaw (Brauns & Melkus 1961, docs/model.md part A), state (y, psi, ydot, psidot):

    e1 = y + l1 sin psi - (D/2)(1 - cos psi) - r1(x + l1)      left front slipper
    e2 = y + l1 sin psi + (D/2)(1 - cos psi) - r2(x + l1)      right front
    e3 = y - l2 sin psi - (D/2)(1 - cos psi) - r1(x - l2)      left rear
    e4 = y - l2 sin psi + (D/2)(1 - cos psi) - r2(x - l2)      right rear
    S_i = -k_i dz(e_i),  dz = dead zone: e - upper above upper, e + lower below -lower, else 0
          (or, for the identifier on rails it does not know, E[dz(e_i - r)] over a normal rail
          offset r of each rail's RMS: `_blurred_spring`, P_BLUR_LEFT and _RIGHT)
          the gaps mirrored left to right: left slippers (1, 3) lower = p_in, upper = p_out,
          right slippers (2, 4) lower = p_out, upper = p_in (inner play toward the track centre)
    Y = q D^2 c_y_beta beta,  N = q D^3 (c_n_beta beta + c_n_r psidot D / U),  beta = psi - ydot / U
    T* = m dU/dt + q A_drag                                     thrust surplus at the coupling
    m ydd    = Y + S1 + S2 + S3 + S4 + W(t)
    Iz psidd = N + S1 (l1 cos psi - D/2 sin psi) + S2 (l1 cos psi + D/2 sin psi)
                 - S3 (l2 cos psi + D/2 sin psi) - S4 (l2 cos psi - D/2 sin psi) + T* l3 sin psi
                 + W(t) x_cp                                    the wind's centre of pressure

  (implemented in `_lateral`; the aerodynamic terms are written with q beta =
  (rho/2)(U^2 psi - U ydot) so that nothing divides by U.)

B. Vertical/pitch monorail sled (docs/model.md part B), q = (z_b, theta_b, z_w1, z_w2):

    M qdd + C qdot + K q = (0, 0, kt1 z1(t), kt2 z2(t)),   z1 = zr(x + L1),  z2 = zr(x - L2)

  (matrices in `vertical_matrices`.)

Integration. The lateral model: classical RK4 with an error estimate that costs no
evaluation (see _rk4_error), with event location. Steps end
exactly on every sample time (and on the profile's breakpoints, where the thrust jumps), are
never longer than integration.step, and with integration.rtol > 0 are chosen so that each
step's error estimate is within rtol of each state's size; a step that is not is rejected
and retried shorter. Each step is integrated with the slippers' contact modes fixed (the dead
zone continued smoothly past its edges), so the right-hand side is smooth over the step; if a
slipper's displacement has crossed an edge of its play, the crossing is the first root of the
cubic Hermite interpolant of e_i (through its extrema, so a grazing touch inside a step is
caught too), the step is cut there, that slipper's mode switched and the rest integrated
anew. The derivative at the end of a step is the next step's first stage and the sample
record, so neither costs an extra evaluation. The vertical model is linear and time-invariant:
it is advanced by its exact transition matrix, with the rail input linear in time over its
step (integration.vertical_step, short enough to sample the rail under the slippers).
Compiled with numba (docs/performance.md: why numba). `advance` is built ahead of time by
sled_ros.warmup into an extension module that a process loads without numba (BUILD); where
that build is missing or older than this source, numba compiles the kernels when one is first
called. The matrices, constants and packing here serve `sled modes` and `sled analyze`, which
load neither numba nor scipy (see `njit`).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .ahead_of_time import Build
from .profile import thrust_surplus


class _Kernel:
    """A function to be compiled by numba.njit(**options) when any kernel is first called."""

    def __init__(self, fn, options):
        self.fn, self.options = fn, options

    def __call__(self, *args):
        built = _ahead_of_time() if self.fn.__name__ == 'advance' else None
        return (built or _compiled()[self.fn.__name__])(*args)


def njit(**options):
    """numba.njit, deferred: numba is imported, and every kernel of this module made a numba
    function in its place, at the first call of one (a kernel's callees are globals that numba
    resolves when it compiles the caller, so all are replaced at once)."""
    return lambda fn: _Kernel(fn, options)


def _compiled() -> dict:
    import numba
    names = globals()
    for name, value in list(names.items()):
        if isinstance(value, _Kernel):
            names[name] = numba.njit(**value.options)(value.fn)
    return names


# `advance` as the ahead-of-time build exports it: C-contiguous float64 arrays, except counts
ADVANCE_SIGNATURE = ('UniTuple(i8, 2)(f8[::1], f8[::1], i8, i8, f8, i8, f8[::1], f8[:, ::1], f8[:, ::1], '
                     'f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], i8[::1], f8[::1])')
BUILD = Build('sled_kernel', __file__, {'advance': ADVANCE_SIGNATURE})


def built_ahead_of_time() -> bool:
    """Whether this process will load `advance` built ahead of time (else numba compiles it)."""
    return BUILD.file() is not None


def _ahead_of_time():
    """The built `advance`, put in place of the kernel, or None (no build of this source, one
    that does not load, or SLED_ROS_JIT set)."""
    module = BUILD.load()
    if module is None:
        return None
    globals()['advance'] = module.advance
    return module.advance

# ---- packed parameter vector (built by pack_parameters) -------------------------------
(P_INV_M, P_INV_IZ, P_M, P_L1, P_L2, P_L3, P_HALF_D, P_YB, P_NB, P_NR, P_DRAG, P_KF, P_KR,
 P_PIN, P_POUT, P_WIND, P_GUST_A, P_GUST_T0, P_GUST_T, P_SMALL, P_MAX_ANGLE, P_MAX_DISP,
 P_VL1, P_VL2, P_KT, P_RAIL_X0, P_RAIL_INV_DX, P_RAIL_N, P_N_BREAKS, P_MODEL, P_WIND_X,
 P_RTOL, P_H_MAX, P_BLUR_LEFT, P_BLUR_RIGHT) = range(35)
N_PARAMS = 35
# Sizes of the rail and profile arrays live in p: a compiled helper that reads an array
# argument's shape costs ~40 ns per call (numba reference counting), too much in the loop.
LATERAL, VERTICAL = 1, 2  # bits of P_MODEL

# ---- state: lateral (y, psi, ydot, psidot); vertical (q, qdot) ------------------------
N_LATERAL, N_VERTICAL = 4, 8

# ---- output channels, one row per sample -----------------------------------------------
CHANNELS = (
    't', 'x', 'u', 'accel', 'thrust', 'phase',
    'y', 'y_rate', 'y_accel', 'psi', 'psi_rate', 'psi_accel',
    'e1', 'e2', 'e3', 'e4', 'e1_rate', 'e2_rate', 'e3_rate', 'e4_rate', 's1', 's2', 's3', 's4',
    'y_front', 'y_rear', 'y_front_rate', 'y_rear_rate', 's_front', 's_rear',
    'z', 'z_rate', 'z_accel', 'theta', 'theta_rate', 'theta_accel',
    'gap1', 'gap2', 'gap1_rate', 'gap2_rate', 'contact1', 'contact2',
    'small_angle',
)
CH = {name: i for i, name in enumerate(CHANNELS)}
(C_T, C_X, C_U, C_ACCEL, C_THRUST, C_PHASE,
 C_Y, C_YD, C_YDD, C_PSI, C_PSID, C_PSIDD,
 C_E1, C_E2, C_E3, C_E4, C_ED1, C_ED2, C_ED3, C_ED4, C_S1, C_S2, C_S3, C_S4,
 C_YF, C_YR, C_YFD, C_YRD, C_SF, C_SR,
 C_Z, C_ZD, C_ZDD, C_TH, C_THD, C_THDD,
 C_GAP1, C_GAP2, C_GAP1D, C_GAP2D, C_FC1, C_FC2,
 C_SMALL) = range(len(CHANNELS))

# Compiled helpers: cached on disk, NumPy's float semantics, and no reference counting of
# their array arguments (they never allocate, and counting made the per-sample record
# several times slower).
HELPER = dict(cache=True, error_model='numpy', _nrt=False)

# advance() status codes
OK, DIVERGED, NON_FINITE = 0, 2, 3
MAX_EVENT_SPLITS = 16  # contact changes located in one step (four slippers, two edges each)
# error control (integration.rtol): the step grows at most fivefold from one to the next, is
# accepted whatever its error below H_MIN, and a component's tolerance is rtol times its size,
# never less than rtol times these floors (a state at rest has no size)
GROWTH_MAX, H_MIN = 5.0, 1e-10  # -, s
FLOOR_DISPLACEMENT, FLOOR_RATE = 1e-6, 1e-4  # m or rad; m/s or rad/s
EDGE_TOL = 1e-14  # m: a slipper this close to an edge of its play is on the edge


def vertical_matrices(cfg: Mapping) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the 4-DOF monorail sled (docs/model.md part B), q = (z_b, theta_b, z_w1, z_w2)."""
    mb, iyy, mw = cfg['vertical.mass_body'], cfg['vertical.inertia_y'], cfg['vertical.mass_slipper']
    kb, cb, kt = cfg['vertical.damper.stiffness'], cfg['vertical.damper.damping'], cfg['vertical.contact.stiffness']
    l1 = cfg['vertical.a1'] - cfg['vertical.e1']
    l2 = cfg['vertical.a2'] - cfg['vertical.e2']

    def pattern(b1, b2, t1, t2):
        return np.array([
            [b1 + b2, -(b1 * l1 - b2 * l2), -b1, -b2],
            [-(b1 * l1 - b2 * l2), b1 * l1**2 + b2 * l2**2, b1 * l1, -b2 * l2],
            [-b1, b1 * l1, b1 + t1, 0.0],
            [-b2, -b2 * l2, 0.0, b2 + t2],
        ])

    return np.diag([mb, iyy, mw, mw]), pattern(cb, cb, 0.0, 0.0), pattern(kb, kb, kt, kt)


def vertical_state_space(cfg: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of d/dt (q, qdot) = A (q, qdot) + B (z1, z2)."""
    mass, damping, stiffness = vertical_matrices(cfg)
    inv_m = np.linalg.inv(mass)
    a = np.block([[np.zeros((4, 4)), np.eye(4)], [-inv_m @ stiffness, -inv_m @ damping]])
    b = np.zeros((8, 2))
    b[6, 0] = b[7, 1] = cfg['vertical.contact.stiffness'] / cfg['vertical.mass_slipper']
    return a, b


def expm(a: np.ndarray) -> np.ndarray:
    """The matrix exponential, by scaling and squaring a Taylor series (numpy only: importing
    scipy.linalg costs `sled run` 0.13 s). The matrix is first balanced, B = D^-1 A D with D
    diagonal powers of two (exact), so that a row and its column weigh the same (the vertical
    model's positions and rates differ in scale by its frequencies); B is halved until its
    1-norm is at most 1/4, where 18 terms leave an error below 1e-26 of it, the series is
    squared back, and exp(A) = D exp(B) D^-1."""
    b, d = np.array(a, dtype=float), np.ones(len(a))
    for _ in range(20):
        changed = False
        for i in range(len(b)):
            column, row = np.abs(b[:, i]).sum() - abs(b[i, i]), np.abs(b[i, :]).sum() - abs(b[i, i])
            if column > 0 and row > 0:
                f = 2.0 ** round(0.5 * np.log2(row / column))
                if f != 1.0:
                    b[:, i] *= f
                    b[i, :] /= f
                    d[i] *= f
                    changed = True
        if not changed:
            break
    norm = np.abs(b).sum(axis=0).max()
    squarings = int(np.ceil(np.log2(norm / 0.25))) if norm > 0.25 else 0
    scaled = b / 2.0**squarings
    term = out = np.eye(len(b))
    for k in range(1, 19):
        term = term @ scaled / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out * d[:, None] / d[None, :]


def vertical_transition(cfg: Mapping, h: float) -> np.ndarray:
    """Exact discretization over a step h with the input linear in time (first-order hold):
    x(t + h) = Phi x(t) + G0 u(t) + G1 u(t + h). Returned stacked as [Phi | G0 | G1] (8 x 12)."""
    a, b = vertical_state_space(cfg)
    # expm of [[A h, B h, 0], [0, 0, I], [0, 0, 0]] gives Phi, Gamma1 and Gamma2 (Van Loan)
    big = np.zeros((12, 12))
    big[:8, :8] = a * h
    big[:8, 8:10] = b * h
    big[8:10, 10:12] = np.eye(2)
    e = expm(big)
    phi, gamma1, gamma2 = e[:8, :8], e[:8, 8:10], e[:8, 10:12]
    return np.hstack([phi, gamma1 - gamma2, gamma2])


def pack_parameters(cfg: Mapping, model_bits: int, rails: np.ndarray, rail_x0: float, rail_dx: float,
                    segs: np.ndarray, blur: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The parameter vector the compiled kernels read, from a complete configuration
    (rails: the rail profiles as rows, segs: the profile breakpoints as columns; blur: the
    standard deviations [m] of the left and right rails' offsets that the slipper forces are
    averaged over, both 0 for the sharp dead zone, Simulation.contact_blur)."""
    p = np.zeros(N_PARAMS)
    rho, d = cfg['aero.rho'], cfg['lateral.gauge']
    p[P_M] = cfg['lateral.mass']
    p[P_INV_M], p[P_INV_IZ] = 1.0 / cfg['lateral.mass'], 1.0 / cfg['lateral.inertia_z']
    p[P_L1], p[P_L2], p[P_L3] = cfg['lateral.l_front'], cfg['lateral.l_rear'], cfg['lateral.l_coupling']
    p[P_HALF_D] = d / 2
    p[P_YB] = rho / 2 * d**2 * cfg['aero.c_y_beta']  # Y = Yb (U^2 psi - U ydot)
    p[P_NB] = rho / 2 * d**3 * cfg['aero.c_n_beta']  # N = Nb (U^2 psi - U ydot) + Nr U psidot
    p[P_NR] = rho / 2 * d**4 * cfg['aero.c_n_r']
    p[P_DRAG] = rho / 2 * cfg['aero.drag_area']  # F_drag = P_DRAG U^2
    p[P_KF], p[P_KR] = cfg['slipper.front.stiffness'], cfg['slipper.rear.stiffness']
    p[P_PIN], p[P_POUT] = cfg['slipper.play_inner'], cfg['slipper.play_outer']
    p[P_WIND], p[P_GUST_A] = cfg['wind.force'], cfg['wind.gust.amplitude']
    p[P_GUST_T0], p[P_GUST_T] = cfg['wind.gust.start'], cfg['wind.gust.duration']
    p[P_WIND_X] = cfg['wind.x_cp']
    p[P_SMALL], p[P_MAX_ANGLE] = cfg['limits.small_angle'], cfg['limits.max_angle']
    p[P_MAX_DISP] = cfg['limits.max_displacement']
    p[P_VL1] = cfg['vertical.a1'] - cfg['vertical.e1']
    p[P_VL2] = cfg['vertical.a2'] - cfg['vertical.e2']
    p[P_KT] = cfg['vertical.contact.stiffness']
    p[P_RAIL_X0], p[P_RAIL_INV_DX], p[P_RAIL_N] = rail_x0, 1.0 / rail_dx, rails.shape[1]
    p[P_N_BREAKS] = segs.shape[1]
    p[P_MODEL] = model_bits
    p[P_RTOL], p[P_H_MAX] = cfg['integration.rtol'], cfg['integration.step']
    p[P_BLUR_LEFT], p[P_BLUR_RIGHT] = blur
    return p


def initial_state(cfg: Mapping, rail_front: float = 0.0, rail_rear: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(lateral, vertical) state at t = 0. The vertical model starts at rest at its static
    equilibrium on the rail as it lies under the slippers (rail heights rail_front,
    rail_rear [m]: K q = (0, 0, kt z1, kt z2)), plus initial.z and initial.theta (docs/model.md
    B), so that a rail that is merely offset or tilted sets nothing ringing."""
    lateral = np.array([cfg['initial.y'], cfg['initial.psi'], 0.0, 0.0])
    _, _, stiffness = vertical_matrices(cfg)
    kt = cfg['vertical.contact.stiffness']
    vertical = np.zeros(N_VERTICAL)
    vertical[:4] = np.linalg.solve(stiffness, [0.0, 0.0, kt * rail_front, kt * rail_rear])
    vertical[0] += cfg['initial.z']
    vertical[1] += cfg['initial.theta']
    return lateral, vertical


# ---- compiled kernels ------------------------------------------------------------------
@njit(**HELPER)
def _rail_cell(x, p):
    """Cell of the rail grid containing x: (index i, fraction within [i, i + 1])."""
    s = (x - p[P_RAIL_X0]) * p[P_RAIL_INV_DX]
    i = int(np.floor(s))
    last = int(p[P_RAIL_N]) - 2
    if i < 0:
        i = 0
    elif i > last:
        i = last
    return i, s - i


@njit(**HELPER)
def _rail(i, f, p, rails, row):
    """Linear interpolation of rail profile `row` in cell (i, f): (value [m], slope d/dx)."""
    slope = rails[row, i + 1] - rails[row, i]
    return rails[row, i] + f * slope, slope * p[P_RAIL_INV_DX]


@njit(**HELPER)
def _segment(t, p, segs):
    """Index of the profile segment containing t (segs rows: t, x, u, a, phase)."""
    n = int(p[P_N_BREAKS])
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if segs[0, mid] <= t:
            lo = mid + 1
        else:
            hi = mid
    return min(max(lo - 1, 0), n - 2)


@njit(**HELPER)
def _profile(t, p, segs):
    """(x [m], U [m/s], dU/dt [m/s^2]) of the prescribed motion at t."""
    i = _segment(t, p, segs)
    tau = t - segs[0, i]
    a = segs[3, i]
    return segs[1, i] + segs[2, i] * tau + 0.5 * a * tau * tau, segs[2, i] + a * tau, a


@njit(**HELPER, inline='always')
def _gaps(i, p):
    """(lower, upper): slipper i's play below and above e = 0. The inner play closes toward
    the track centre, so it is below on the left rail (slippers 0, 2: y is positive to the
    left) and above on the right (1, 3): left and right mirrored (docs/model.md A)."""
    if i % 2 == 0:
        return p[P_PIN], p[P_POUT]
    return p[P_POUT], p[P_PIN]


@njit(**HELPER)
def _contact(e, lower, upper):
    """Contact mode of a slipper at displacement e: +1 beyond upper, -1 beyond -lower, else 0."""
    if e > upper:
        return 1
    if e < -lower:
        return -1
    return 0


@njit(**HELPER)
def _spring(e, mode, lower, upper):
    """Deflection of the slipper beam in contact mode `mode`: the dead zone dz(e) of docs/model.md,
    continued smoothly past the edge while a step is integrated in one mode."""
    if mode == 1:
        return e - upper
    if mode == -1:
        return e + lower
    return 0.0


# E[(X - c)+] for X ~ N(e, sigma^2) is sigma g((e - c) / sigma), g(a) = a Phi(a) + phi(a) (g' = Phi):
# tabulated for the kernel on [-8, 8] (below, g < 1e-16; above, g = a within 1e-16), a cubic
# Hermite between nodes 1/128 apart (error below 4e-12), because erfc and exp at every
# evaluation made the blurred model three times slower
G_MIN, G_STEP, G_INTERVALS = -8.0, 1.0 / 128.0, 2048
_G_NODES = G_MIN + G_STEP * np.arange(G_INTERVALS + 1)
G_SLOPE = np.array([0.5 * math.erfc(-a / math.sqrt(2.0)) for a in _G_NODES])
G_VALUE = _G_NODES * G_SLOPE + np.exp(-0.5 * _G_NODES**2) / math.sqrt(2.0 * math.pi)


@njit(**HELPER)
def _g(a):
    """a Phi(a) + phi(a), from the table."""
    if a <= G_MIN:
        return 0.0
    s = (a - G_MIN) / G_STEP
    i = int(s)
    if i >= G_INTERVALS:
        return a
    t = s - i
    u = 1.0 - t
    return ((1.0 + 2.0 * t) * u * u * G_VALUE[i] + t * u * u * G_STEP * G_SLOPE[i]
            + t * t * (3.0 - 2.0 * t) * G_VALUE[i + 1] - t * t * u * G_STEP * G_SLOPE[i + 1])


@njit(**HELPER, inline='always')
def _blurred(p):
    """Whether the slipper forces are the blurred dead zone's (Simulation.contact_blur)."""
    return p[P_BLUR_LEFT] > 0.0 or p[P_BLUR_RIGHT] > 0.0


@njit(**HELPER)
def _blurred_spring(e, lower, upper, sigma):
    """The dead zone's deflection expected when the rail under the slipper is offset by a
    normal variable of standard deviation sigma [m] (the identifier's model of a rail it does
    not know): E[dz(e - r)] = E[(X - upper)+] - E[(-lower - X)+], X ~ N(e, sigma^2), each
    sigma g(.) (above). sigma 0: the sharp dead zone (a rail that is straight)."""
    if sigma <= 0.0:
        return e - upper if e > upper else (e + lower if e < -lower else 0.0)
    return sigma * (_g((e - upper) / sigma) - _g((-lower - e) / sigma))


@njit(**HELPER, inline='always')
def _lateral(t, y, psi, yd, psid, modes, p, segs, rails):
    """The lateral equations of motion at (t, state), the slippers in contact modes `modes`.

    Returns (ydd, psidd, e1..e4, e1_rate..e4_rate, S1..S4, thrust surplus).
    """
    x, u, a = _profile(t, p, segs)
    l1, l2, hd = p[P_L1], p[P_L2], p[P_HALF_D]
    sp, cp = np.sin(psi), np.cos(psi)
    bow = hd * (1.0 - cp)  # (D/2)(1 - cos psi)
    bow_rate = hd * sp * psid
    i, f = _rail_cell(x + l1, p)  # left and right rails under the front beam
    r1f, g1f = _rail(i, f, p, rails, 0)
    r2f, g2f = _rail(i, f, p, rails, 1)
    i, f = _rail_cell(x - l2, p)  # and under the rear beam
    r1r, g1r = _rail(i, f, p, rails, 0)
    r2r, g2r = _rail(i, f, p, rails, 1)
    front, rear = y + l1 * sp, y - l2 * sp
    front_rate, rear_rate = yd + l1 * cp * psid, yd - l2 * cp * psid
    e1, e2 = front - bow - r1f, front + bow - r2f
    e3, e4 = rear - bow - r1r, rear + bow - r2r
    p_in, p_out = p[P_PIN], p[P_POUT]  # left slippers (lower, upper) = (p_in, p_out); right mirrored
    if _blurred(p):  # the force expected over the rails' distribution
        s1 = -p[P_KF] * _blurred_spring(e1, p_in, p_out, p[P_BLUR_LEFT])
        s2 = -p[P_KF] * _blurred_spring(e2, p_out, p_in, p[P_BLUR_RIGHT])
        s3 = -p[P_KR] * _blurred_spring(e3, p_in, p_out, p[P_BLUR_LEFT])
        s4 = -p[P_KR] * _blurred_spring(e4, p_out, p_in, p[P_BLUR_RIGHT])
    else:
        s1 = -p[P_KF] * _spring(e1, modes[0], p_in, p_out)
        s2 = -p[P_KF] * _spring(e2, modes[1], p_out, p_in)
        s3 = -p[P_KR] * _spring(e3, modes[2], p_in, p_out)
        s4 = -p[P_KR] * _spring(e4, modes[3], p_out, p_in)
    u2beta = u * u * psi - u * yd  # U^2 beta
    thrust = p[P_M] * a + p[P_DRAG] * u * u
    wind = p[P_WIND]
    if p[P_GUST_T] > 0.0:  # 1-cosine gust
        tau = t - p[P_GUST_T0]
        if 0.0 <= tau <= p[P_GUST_T]:
            wind += p[P_GUST_A] * 0.5 * (1.0 - np.cos(2.0 * np.pi * tau / p[P_GUST_T]))
    ydd = (p[P_YB] * u2beta + s1 + s2 + s3 + s4 + wind) * p[P_INV_M]
    psidd = (p[P_NB] * u2beta + p[P_NR] * u * psid
             + s1 * (l1 * cp - hd * sp) + s2 * (l1 * cp + hd * sp)
             - s3 * (l2 * cp + hd * sp) - s4 * (l2 * cp - hd * sp)
             + thrust * p[P_L3] * sp + wind * p[P_WIND_X]) * p[P_INV_IZ]
    return (ydd, psidd, e1, e2, e3, e4,
            front_rate - bow_rate - g1f * u, front_rate + bow_rate - g2f * u,
            rear_rate - bow_rate - g1r * u, rear_rate + bow_rate - g2r * u,
            s1, s2, s3, s4, thrust)


@njit(**HELPER)
def _modes_of(d, p):
    """Contact modes of the four slippers from their displacements in d."""
    p_in, p_out = p[P_PIN], p[P_POUT]
    return (_contact(d[2], p_in, p_out), _contact(d[3], p_out, p_in),
            _contact(d[4], p_in, p_out), _contact(d[5], p_out, p_in))


@njit(**HELPER)
def _rk4(t, h, s, d1, modes, p, segs, rails):
    """One classical RK4 step of the lateral model in fixed contact modes from state
    s = (y, psi, ydot, psidot), d1 = _lateral at (t, s). Returns (the state at t + h, the
    fourth stage k4 = (ydot, psidot, ydd, psidd) for _rk4_error)."""
    h2 = 0.5 * h
    y, psi, yd, psid = s[0], s[1], s[2], s[3]
    d2 = _lateral(t + h2, y + h2 * yd, psi + h2 * psid, yd + h2 * d1[0], psid + h2 * d1[1], modes, p, segs, rails)
    yd2, psid2 = yd + h2 * d1[0], psid + h2 * d1[1]
    d3 = _lateral(t + h2, y + h2 * yd2, psi + h2 * psid2, yd + h2 * d2[0], psid + h2 * d2[1], modes, p, segs, rails)
    yd3, psid3 = yd + h2 * d2[0], psid + h2 * d2[1]
    d4 = _lateral(t + h, y + h * yd3, psi + h * psid3, yd + h * d3[0], psid + h * d3[1], modes, p, segs, rails)
    yd4, psid4 = yd + h * d3[0], psid + h * d3[1]
    h6 = h / 6.0
    s1 = (y + h6 * (yd + 2.0 * yd2 + 2.0 * yd3 + yd4),
          psi + h6 * (psid + 2.0 * psid2 + 2.0 * psid3 + psid4),
          yd + h6 * (d1[0] + 2.0 * d2[0] + 2.0 * d3[0] + d4[0]),
          psid + h6 * (d1[1] + 2.0 * d2[1] + 2.0 * d3[1] + d4[1]))
    return s1, (yd4, psid4, d4[0], d4[1])


@njit(**HELPER, inline='always')
def _rk4_error(h, s1, k4, d5):
    """An estimate of an RK4 step's error for each component, free of evaluations: the
    derivative at the step's end, d5 (= _lateral at s1, needed anyway as the next step's
    first stage), is a fifth stage; the third-order solution that weighs it instead of the
    fourth stage, y + h (k1 + 2 k2 + 2 k3 + k5) / 6, differs from RK4's by h (k4 - k5) / 6.
    That is the error of the third-order solution, O(h^4): it bounds RK4's own, O(h^5)."""
    h6 = h / 6.0
    return (h6 * (k4[0] - s1[2]), h6 * (k4[1] - s1[3]), h6 * (k4[2] - d5[0]), h6 * (k4[3] - d5[1]))


@njit(**HELPER)
def _cubic(theta, g0, c1, c2, c3):
    return g0 + theta * (c1 + theta * (c2 + theta * c3))


@njit(**HELPER)
def _first_exit(g0, m0, g1, m1):
    """First theta in [0, 1] at which the cubic Hermite interpolant g(theta) (g(0) = g0,
    g'(0) = m0, g(1) = g1, g'(1) = m1) drops to zero or below, g > 0 being the side the
    slipper is on; 2.0 if it stays there. A dip between two positive samples (a grazing
    touch) is found through the cubic's extrema; a start already on the other side (or on
    the edge and moving out) is an exit at 0."""
    if g0 < -EDGE_TOL or (g0 <= EDGE_TOL and m0 <= 0.0):
        return 0.0
    # quick reject, exact: g = linear + t(1-t)[(1-t)(m0-d) - t(m1-d)], d = g1 - g0, so g
    # strays from the line between g0 and g1 by at most max(|m0-d|, |m1-d|) / 4
    d = g1 - g0
    if min(g0, g1) > 0.25 * max(abs(m0 - d), abs(m1 - d)):
        return 2.0
    c1 = m0
    c2 = -3.0 * g0 - 2.0 * m0 + 3.0 * g1 - m1
    c3 = 2.0 * g0 + m0 - 2.0 * g1 + m1
    # the extrema of g inside (0, 1), ordered; 1.0 where there is none
    ra, rb = 1.0, 1.0
    if c3 != 0.0:
        disc = c2 * c2 - 3.0 * c3 * c1
        if disc > 0.0:
            root = np.sqrt(disc)
            x1, x2 = (-c2 - root) / (3.0 * c3), (-c2 + root) / (3.0 * c3)
            lo_x, hi_x = min(x1, x2), max(x1, x2)
            if 0.0 < lo_x < 1.0:
                ra = lo_x
                rb = hi_x if hi_x < 1.0 else 1.0
            elif 0.0 < hi_x < 1.0:
                ra = hi_x
    elif c2 != 0.0 and 0.0 < -c1 / (2.0 * c2) < 1.0:
        ra = -c1 / (2.0 * c2)
    lo = 0.0
    for hi in (ra, rb, 1.0):  # the first interval whose end is on the other side
        if hi > lo and _cubic(hi, g0, c1, c2, c3) <= 0.0:
            for _ in range(40):  # bisection to 1e-12 of the step
                mid = 0.5 * (lo + hi)
                if _cubic(mid, g0, c1, c2, c3) > 0.0:
                    lo = mid
                else:
                    hi = mid
            return hi
        lo = max(lo, hi)
    return 2.0


@njit(**HELPER)
def _first_contact_change(h, d0, d1, modes, p, on_edge, on_side):
    """(fraction of the step, slipper, new mode, edge) of the first contact change in a
    step integrated in fixed `modes`; fraction 2.0 if none. d0, d1: _lateral at the ends.
    Slipper `on_edge` starts on edge `on_side` (+1 upper, -1 lower): it has just crossed it,
    whatever the interpolation error of the crossing left in its displacement."""
    first, which, new_mode, side = 2.0, -1, 0, 0
    for i in range(4):
        e0, e1, r0, r1 = d0[2 + i], d1[2 + i], d0[6 + i] * h, d1[6 + i] * h
        lower, upper = _gaps(i, p)
        mode = modes[i]
        if mode >= 0:  # the upper edge: below it in mode 0, above it in mode 1
            sign = -1.0 if mode == 0 else 1.0
            g0 = 0.0 if (i == on_edge and on_side == 1) else sign * (e0 - upper)
            theta = _first_exit(g0, sign * r0, sign * (e1 - upper), sign * r1)
            if theta < first:
                first, which, new_mode, side = theta, i, 1 - mode, 1
        if mode <= 0:  # the lower edge: above it in mode 0, below it in mode -1
            sign = 1.0 if mode == 0 else -1.0
            g0 = 0.0 if (i == on_edge and on_side == -1) else sign * (e0 + lower)
            theta = _first_exit(g0, sign * r0, sign * (e1 + lower), sign * r1)
            if theta < first:
                first, which, new_mode, side = theta, i, -1 - mode, -1
    return first, which, new_mode, side


@njit(**HELPER)
def _with_mode(modes, i, mode):
    return (mode if i == 0 else modes[0], mode if i == 1 else modes[1],
            mode if i == 2 else modes[2], mode if i == 3 else modes[3])


@njit(**HELPER)
def _error_ratio(s, s1, err, ctl, rtol):
    """The largest of the step's error estimates over its tolerance: rtol times the component's
    size (the larger of its values at both ends, its peak so far in the run and a floor)."""
    worst = 0.0
    for i in range(4):
        floor = FLOOR_DISPLACEMENT if i < 2 else FLOOR_RATE
        scale = rtol * max(abs(s[i]), abs(s1[i]), ctl[1 + i], floor)
        worst = max(worst, abs(err[i]) / scale)
    return worst


@njit(**HELPER)
def _lateral_to(t, t_end, lat, d, modes, p, segs, rails, counts, ctl):
    """Advance the lateral state `lat` (in place) from t to t_end, ending exactly there.

    Steps of at most integration.step (P_H_MAX), as many equal ones as fit; with
    integration.rtol > 0 the step is also chosen so that each step's error estimate stays
    within its tolerance (_error_ratio), a rejected step retried shorter. Each step is
    integrated with the contact modes fixed, so that its right-hand side is smooth and the
    interpolant that locates a contact change is accurate; the step is cut at the change
    (counted in counts[0]), that slipper's mode switched, and integration goes on from there.
    counts[1]: accepted steps, counts[2]: rejected ones. ctl: (the next step to try, the
    peak |y|, |psi|, |ydot|, |psidot| so far). d: _lateral at (t, lat) in `modes`.
    Returns (_lateral at t_end, the modes there).
    """
    s = (lat[0], lat[1], lat[2], lat[3])
    rtol, h_max = p[P_RTOL], p[P_H_MAX]
    locate = (p[P_PIN] > 0.0 or p[P_POUT] > 0.0) and not _blurred(p)  # a blurred dead zone is smooth
    on_edge, on_side, events = -1, 0, 0
    while t < t_end:
        h_try = h_max if rtol == 0.0 else min(ctl[0], h_max)
        # equal pieces of what is left, none longer than h_max nor more than a tenth over h_try
        pieces = max(1.0, np.ceil((t_end - t) / h_max - 1e-9), np.ceil((t_end - t) / (1.1 * h_try) - 1e-9))
        t1 = t_end if pieces == 1.0 else t + (t_end - t) / pieces
        h = t1 - t
        s1, k4 = _rk4(t, h, s, d, modes, p, segs, rails)
        d1 = _lateral(t1, s1[0], s1[1], s1[2], s1[3], modes, p, segs, rails)
        ratio = 0.0
        if rtol > 0.0:
            ratio = _error_ratio(s, s1, _rk4_error(h, s1, k4, d1), ctl, rtol)
            if ratio > 1.0 and h > H_MIN:
                ctl[0] = h * max(0.2, 0.9 * ratio ** -0.25)
                counts[2] += 1
                continue
        if locate and events < MAX_EVENT_SPLITS:
            theta, which, new_mode, side = _first_contact_change(h, d, d1, modes, p, on_edge, on_side)
            if theta <= 1.0:
                # step exactly to the contact change, switch that slipper's mode, go on from there
                t_hit = t1 if theta == 1.0 else t + theta * h
                if t_hit > t:
                    s, _ = _rk4(t, t_hit - t, s, d, modes, p, segs, rails)
                modes = _with_mode(modes, which, new_mode)
                on_edge, on_side = which, side
                d = _lateral(t_hit, s[0], s[1], s[2], s[3], modes, p, segs, rails)
                t = t_hit
                counts[0] += 1
                events += 1
                continue
        s, d, t = s1, d1, t1
        on_edge, events = -1, 0
        counts[1] += 1
        for i in range(4):
            ctl[1 + i] = max(ctl[1 + i], abs(s[i]))
        if rtol > 0.0:
            # the next step from this one's error (as h^4), growing at most fivefold over the
            # one tried: a short piece that ends on t_end says little about a longer step
            ctl[0] = GROWTH_MAX * max(h, h_try) if ratio == 0.0 else min(0.9 * h * ratio ** -0.25,
                                                                          GROWTH_MAX * max(h, h_try))
    lat[0], lat[1], lat[2], lat[3] = s[0], s[1], s[2], s[3]
    return d, modes


@njit(**HELPER)
def _rail_input(t, p, segs, rails):
    """Rail heights under the vertical model's slippers at t, and their rates."""
    x, u, _ = _profile(t, p, segs)
    i, f = _rail_cell(x + p[P_VL1], p)
    z1, g1 = _rail(i, f, p, rails, 2)
    i, f = _rail_cell(x - p[P_VL2], p)
    z2, g2 = _rail(i, f, p, rails, 2)
    return z1, z2, g1 * u, g2 * u


@njit(**HELPER)
def _vertical_step(q, za, zb, tr, tmp):
    """q <- exact step of the linear vertical model (tr: [Phi | G0 | G1] of the step);
    za, zb: rail heights (z1, z2) under the slippers at the start and end of the step."""
    for i in range(8):
        acc = tr[i, 8] * za[0] + tr[i, 9] * za[1] + tr[i, 10] * zb[0] + tr[i, 11] * zb[1]
        for j in range(8):
            acc += tr[i, j] * q[j]
        tmp[i] = acc
    for i in range(8):
        q[i] = tmp[i]


@njit(**HELPER)
def _diverged(lat, q, p):
    """OK, DIVERGED (past the limits) or NON_FINITE."""
    for i in range(4):
        if not np.isfinite(lat[i]):
            return NON_FINITE
    for i in range(8):
        if not np.isfinite(q[i]):
            return NON_FINITE
    max_angle, max_disp = p[P_MAX_ANGLE], p[P_MAX_DISP]
    if abs(lat[1]) > max_angle or abs(q[1]) > max_angle:
        return DIVERGED
    if abs(lat[0]) > max_disp or abs(q[0]) > max_disp or abs(q[2]) > max_disp or abs(q[3]) > max_disp:
        return DIVERGED
    return OK


@njit(**HELPER)
def _record(t, lat, d, q, p, segs, rails, ss_a, ss_b, out, j):
    """Sample j of `out` (zeroed by the caller) from the state at t; d = _lateral there."""
    i = _segment(t, p, segs)
    tau = t - segs[0, i]
    a = segs[3, i]
    x, u = segs[1, i] + segs[2, i] * tau + 0.5 * a * tau * tau, segs[2, i] + a * tau
    out[j, C_T], out[j, C_X], out[j, C_U], out[j, C_ACCEL] = t, x, u, a
    out[j, C_PHASE] = 3.0 if t >= segs[0, int(p[P_N_BREAKS]) - 1] else segs[4, i]
    out[j, C_THRUST] = p[P_M] * a + p[P_DRAG] * u * u
    model = int(p[P_MODEL])
    if model & LATERAL:
        out[j, C_Y], out[j, C_YD], out[j, C_YDD] = lat[0], lat[2], d[0]
        out[j, C_PSI], out[j, C_PSID], out[j, C_PSIDD] = lat[1], lat[3], d[1]
        for c in range(4):
            out[j, C_E1 + c] = d[2 + c]
            out[j, C_ED1 + c] = d[6 + c]
            out[j, C_S1 + c] = d[10 + c]
        l1, l2 = p[P_L1], p[P_L2]
        out[j, C_YF], out[j, C_YR] = lat[0] + l1 * lat[1], lat[0] - l2 * lat[1]
        out[j, C_YFD], out[j, C_YRD] = lat[2] + l1 * lat[3], lat[2] - l2 * lat[3]
        out[j, C_SF], out[j, C_SR] = d[10] + d[11], d[12] + d[13]
    if model & VERTICAL:
        z1, z2, z1d, z2d = _rail_input(t, p, segs, rails)
        # body accelerations: rows 4, 5 of A (q, qdot) + B (z1, z2)
        acc_z = ss_b[4, 0] * z1 + ss_b[4, 1] * z2
        acc_th = ss_b[5, 0] * z1 + ss_b[5, 1] * z2
        for c in range(8):
            acc_z += ss_a[4, c] * q[c]
            acc_th += ss_a[5, c] * q[c]
        out[j, C_Z], out[j, C_ZD], out[j, C_ZDD] = q[0], q[4], acc_z
        out[j, C_TH], out[j, C_THD], out[j, C_THDD] = q[1], q[5], acc_th
        out[j, C_GAP1], out[j, C_GAP2] = q[2] - z1, q[3] - z2
        out[j, C_GAP1D], out[j, C_GAP2D] = q[6] - z1d, q[7] - z2d
        out[j, C_FC1], out[j, C_FC2] = -p[P_KT] * (q[2] - z1), -p[P_KT] * (q[3] - z2)
    small = p[P_SMALL]
    out[j, C_SMALL] = 1.0 if (abs(lat[1]) > small or abs(q[1]) > small) else 0.0


@njit(cache=True, nogil=True, error_model='numpy')
def advance(lat, q, k0, n, rate_hz, n_vsub, p, segs, rails, tr, ss_a, ss_b, out, counts, ctl):
    """Record samples k0 .. k0 + n - 1 (sample k at t = k / rate_hz) into out[0:n] (zeroed),
    integrating the lateral state `lat` and the vertical state `q` in place between them:
    the lateral model by _lateral_to (counts and ctl are its), n_vsub exact vertical steps
    per sample (tr is the vertical transition over 1 / (rate_hz n_vsub)).

    Stops early, before recording a sample whose state is diverged or not finite, and
    returns (samples recorded, status), so that no non-finite value is ever published.
    """
    model = int(p[P_MODEL])
    n_breaks = int(p[P_N_BREAKS])
    tmp = np.empty(8)
    t = k0 / rate_hz
    modes = (0, 0, 0, 0)
    d = _lateral(t, lat[0], lat[1], lat[2], lat[3], modes, p, segs, rails)
    # contact modes from the state (consistent after a live change of play); without play
    # the springs are linear: one mode, nothing to locate
    modes = _modes_of(d, p) if (p[P_PIN] > 0.0 or p[P_POUT] > 0.0) else (1, 1, 1, 1)
    d = _lateral(t, lat[0], lat[1], lat[2], lat[3], modes, p, segs, rails)
    za = _rail_input(t, p, segs, rails)
    for j in range(n):
        status = _diverged(lat, q, p)
        if status != OK:
            return j, status
        k = k0 + j
        t = k / rate_hz
        _record(t, lat, d, q, p, segs, rails, ss_a, ss_b, out, j)
        t_next = (k + 1) / rate_hz
        if model & LATERAL:
            # cut at the profile's breakpoints inside the interval (the thrust jumps there)
            ta = t
            i = _segment(t, p, segs) + 1
            while i < n_breaks - 1 and segs[0, i] < t_next - 1e-12:
                if segs[0, i] > ta:
                    d, modes = _lateral_to(ta, segs[0, i], lat, d, modes, p, segs, rails, counts, ctl)
                    ta = segs[0, i]
                i += 1
            d, modes = _lateral_to(ta, t_next, lat, d, modes, p, segs, rails, counts, ctl)
        if model & VERTICAL:
            hv = (t_next - t) / n_vsub
            for v in range(n_vsub):
                tvb = t_next if v == n_vsub - 1 else t + (v + 1) * hv
                zb = _rail_input(tvb, p, segs, rails)
                _vertical_step(q, za, zb, tr, tmp)
                za = zb
    return n, OK


def reference_lateral_rhs(sim) -> 'callable':
    """The lateral equations of motion in plain numpy, for scipy.integrate.solve_ivp.

    A second, straightforward implementation of the same equations (no packing, no numba,
    no event location), used by the benchmark and by the tests as an independent check of
    the compiled kernel. `sim` is a Simulation (its configuration, profile and rail).
    """
    cfg, profile, rail = sim.cfg, sim.profile, sim.rail
    m, iz = cfg['lateral.mass'], cfg['lateral.inertia_z']
    l1, l2, l3, d = cfg['lateral.l_front'], cfg['lateral.l_rear'], cfg['lateral.l_coupling'], cfg['lateral.gauge']
    rho, c_y, c_nb, c_nr = cfg['aero.rho'], cfg['aero.c_y_beta'], cfg['aero.c_n_beta'], cfg['aero.c_n_r']
    k = np.array([cfg['slipper.front.stiffness']] * 2 + [cfg['slipper.rear.stiffness']] * 2)
    p_in, p_out = cfg['slipper.play_inner'], cfg['slipper.play_outer']
    along = np.array([l1, l1, -l2, -l2])  # slipper positions along the sled
    side = np.array([-1.0, 1.0, -1.0, 1.0])  # left slippers: -(D/2)(1 - cos psi)
    lower = np.where(side < 0, p_in, p_out)  # the inner play closes toward the track centre
    upper = np.where(side < 0, p_out, p_in)
    grid = rail.x
    gust = cfg['wind.gust.amplitude'], cfg['wind.gust.start'], cfg['wind.gust.duration']

    def rhs(t, state):
        y, psi, yd, psid = state
        x, u, a = (float(v) for v in profile.at(t))
        r = np.array([np.interp(x + along[i], grid, rail.left if side[i] < 0 else rail.right) for i in range(4)])
        e = y + along * np.sin(psi) + side * d / 2 * (1 - np.cos(psi)) - r
        s = -k * np.where(e > upper, e - upper, np.where(e < -lower, e + lower, 0.0))
        q_beta = rho / 2 * (u * u * psi - u * yd)
        side_force = q_beta * d**2 * c_y
        yaw_moment = q_beta * d**3 * c_nb + rho / 2 * d**4 * c_nr * u * psid
        thrust = thrust_surplus(cfg, u, a)
        wind = cfg['wind.force']
        if gust[2] > 0 and 0 <= t - gust[1] <= gust[2]:
            wind += gust[0] * 0.5 * (1 - np.cos(2 * np.pi * (t - gust[1]) / gust[2]))
        arms = np.array([l1 * np.cos(psi) - d / 2 * np.sin(psi), l1 * np.cos(psi) + d / 2 * np.sin(psi),
                         -(l2 * np.cos(psi) + d / 2 * np.sin(psi)), -(l2 * np.cos(psi) - d / 2 * np.sin(psi))])
        ydd = (side_force + s.sum() + wind) / m
        psidd = (yaw_moment + arms @ s + thrust * l3 * np.sin(psi) + wind * cfg['wind.x_cp']) / iz
        return [yd, psid, ydd, psidd]

    return rhs
