"""The numba kernel of the world: arm servo, compliant tool, part contact and snaps, sensor filter.

One call of `advance` runs `n_ticks` internal sensor ticks (8 kHz by default); every
sensor_hz / physics_hz ticks it takes one explicit (semi-implicit Euler) physics step. Everything
lives in two float arrays so the kernel allocates nothing: `state` (layout `S_*` below) and
`hooks` (4 x `H_N`, one row per snap: front +y, front -y, back +y, back -y).

Model, per physics step:
- servo: each pose coordinate of the reference moves towards the command with a first-order lag,
  its speed limited by the velocity limit and by braking distance, its change by the acceleration
  limit (twist mode: the reference speed follows the commanded twist within the same limits).
- the TCP translation hangs on the servo reference through a spring-damper (the compliance of the
  arm and its mount); the orientation follows the reference rigidly. The reference itself rides
  on the arm's structure: one lightly damped mode (1 to 3 Hz) that moves it along `mode_dir`,
  loaded by the reaction of the tool's spring (so the controller's accelerations and the snap's
  release make it ring) and shaken by a white force (the rest of the robot and its floor).
- each snap hook is a point of the male part. Outside its slot it touches the female top: a flat
  plateau `chamfer` above the rim, a 45 deg lead-in funnel from radius capture + chamfer down to
  the rim at radius `capture`; penalty contact with damping and regularised Coulomb friction.
  A hook over its slot while the part is tilted more than `engage_tilt` rests on the slot's edge
  (rim height); entering its slot within `capture` and upright, a hook is engaged: the lead ramp deflects the beam by
  y = depth tan(a); P = k_beam y pushes the part inwards and the axial resistance is
  W = P (mu + tan a) / (1 - mu tan a) when pushing ((tan a - mu) / (1 + mu tan a) when backing
  out). Past the undercut the hook releases: the axial force drops, the beam rings (a damped
  oscillation of its lateral force), the back face (retention angle) resists withdrawal, and the
  seat stops the part `seat_gap` further down, with Coulomb friction sideways on the seat (so
  the structure's ringing shows in the lateral forces and the moments of the mated part).
- the gripper holds the part axially up to `grip_force`; beyond, the part slides (slip); beyond
  `max_slip` it drops out.
- the sensor reads the wrench the environment exerts on the tool (contact, impact, weight, minus
  the tool's inertia) about the sensor origin in sensor axes, adds white noise at the internal rate
  and low-pass filters it (first order, `filter_hz`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sim_drivers.geometry import FEMALE_ORIGIN, SENSOR_OFFSET, TOOL_COM
from sim_drivers.params import INDEX

# state layout
S_TICK, S_T = 0, 1
S_REF, S_REFV = 2, 8          # servo reference pose and its velocity (6 each)
S_X, S_V = 14, 17             # TCP position and velocity (3 each)
S_FILT = 20                   # filtered wrench, sensor frame (6)
S_RAW = 26                    # unfiltered noiseless wrench, sensor frame (6)
S_SLIP, S_PRESENT, S_JAM, S_ONSET, S_CONTACT, S_MODE, S_KIND = 32, 33, 34, 35, 36, 37, 38
S_CMD = 39                    # last command (6): pose target (mode 0) or twist (mode 1)
S_Q, S_QV = 45, 46            # the structural mode's displacement and velocity
S_N = 47
# hook layout
H_ENG, H_REL, H_TREL, H_DJAM, H_N = 0, 1, 2, 3, 4
# anomaly codes
KIND_CODES = {None: 0, "misaligned": 1, "wedged": 2, "missing_part": 3, "collision": 4, "slip": 5}

_G = 9.81
# penalty forces stop growing beyond this penetration: a deeper one is already unphysical and
# would release its stored energy at once
_MAX_PEN = 0.005
_V_EPS = 1e-3                 # m/s, least friction and ramp-direction regularisation
_FX, _FY, _FZ = float(FEMALE_ORIGIN[0]), float(FEMALE_ORIGIN[1]), float(FEMALE_ORIGIN[2])
_SX, _SY, _SZ = float(SENSOR_OFFSET[0]), float(SENSOR_OFFSET[1]), float(SENSOR_OFFSET[2])
_CX, _CY, _CZ = float(TOOL_COM[0]), float(TOOL_COM[1]), float(TOOL_COM[2])

_I = INDEX
P_WIDTH, P_SNAPY, P_BL, P_BW, P_BH, P_E = (_I["width"], _I["snap_y"], _I["beam_length"],
                                           _I["beam_width"], _I["beam_thickness"], _I["youngs_modulus"])
P_UNDER, P_LEAD, P_RET, P_MU, P_BMASS, P_BZETA, P_PMASS = (
    _I["undercut"], _I["lead_angle"], _I["retention_angle"], _I["friction"], _I["beam_mass"],
    _I["beam_damping"], _I["part_mass"])
P_TILT, P_MUSEAT = _I["engage_tilt"], _I["seat_friction"]
P_MF, P_MZETA, P_MM, P_MDIR, P_MEXC = (_I["mode_freq"], _I["mode_damping"], _I["mode_mass"],
                                       _I["mode_dir"], _I["mode_excitation"])
P_CAP, P_CHAM, P_TOPR, P_GAP, P_KC, P_CC, P_KSEAT, P_CSEAT = (
    _I["capture"], _I["chamfer"], _I["top_radius"], _I["seat_gap"], _I["contact_stiffness"],
    _I["contact_damping"], _I["seat_stiffness"], _I["seat_damping"])
P_FEMX, P_HSCALE = _I["female_x"], _I["undercut_scale"]
P_LAG, P_VL, P_VA, P_AL, P_AA = (_I["servo_lag"], _I["max_lin_vel"], _I["max_ang_vel"],
                                 _I["max_lin_acc"], _I["max_ang_acc"])
P_KA, P_CA, P_MA, P_MT = _I["arm_stiffness"], _I["arm_damping"], _I["arm_mass"], _I["tool_mass"]
P_KAL, P_CAL = _I["arm_lateral_stiffness"], _I["arm_lateral_damping"]
P_GRIP, P_CSLIP, P_MAXSLIP = _I["grip_force"], _I["slip_damping"], _I["max_slip"]
P_FROM, P_JAMD, P_KJAM = _I["active_from"], _I["jam_depth"], _I["jam_stiffness"]
P_CF, P_CDUR, P_CDIR = _I["collision_force"], _I["collision_duration"], _I["collision_dir"]
P_SHZ, P_FHZ, P_NF, P_NT, P_PHZ = (_I["sensor_hz"], _I["filter_hz"], _I["noise_force"],
                                   _I["noise_torque"], _I["physics_hz"])


@njit(cache=True)
def _clip(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def _v_eps(p, force):
    """Regularisation speed of a friction-like force: near rest it acts as a damper of
    force / v_eps, kept below half the critical value of an explicit step (c dt / m < 0.5)."""
    return max(_V_EPS, 2.0 * force / (p[P_PHZ] * p[P_MA]))


@njit(cache=True)
def _rotation(r, p, y, out):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    out[0, 0] = cy * cp
    out[0, 1] = cy * sp * sr - sy * cr
    out[0, 2] = cy * sp * cr + sy * sr
    out[1, 0] = sy * cp
    out[1, 1] = sy * sp * sr + cy * cr
    out[1, 2] = sy * sp * cr - cy * sr
    out[2, 0] = -sp
    out[2, 1] = cp * sr
    out[2, 2] = cp * cr


@njit(cache=True)
def _servo(st, p, dt):
    for i in range(6):
        vmax = p[P_VL] if i < 3 else p[P_VA]
        amax = p[P_AL] if i < 3 else p[P_AA]
        if st[S_MODE] == 0.0:
            err = st[S_CMD + i] - st[S_REF + i]
            speed = min(abs(err) / p[P_LAG], vmax, math.sqrt(2.0 * amax * abs(err)))
            vd = speed if err >= 0 else -speed
        else:
            vd = _clip(st[S_CMD + i], -vmax, vmax)
        dv = _clip(vd - st[S_REFV + i], -amax * dt, amax * dt)
        st[S_REFV + i] += dv
        st[S_REF + i] += st[S_REFV + i] * dt


@njit(cache=True)
def _engaged_force(st, hk, h, p, ex, ey, r, d, vh, t, f):
    """Force on the male part from an engaged hook (base axes, into f); may change hook state."""
    kb = p[P_BW] * p[P_BH] ** 3 * p[P_E] / (4.0 * p[P_BL] ** 3)
    mu, ta, tr = p[P_MU], math.tan(p[P_LEAD]), math.tan(p[P_RET])
    vz = vh[2]
    ymax = p[P_UNDER] * p[P_HSCALE + h]
    drel = ymax / ta
    inward = -1.0 if h < 2 else 1.0
    if r > p[P_CAP]:  # slot walls
        wall = p[P_KC] * min(r - p[P_CAP], _MAX_PEN)
        f[0] -= wall * ex / r
        f[1] -= wall * ey / r
    if hk[h, H_REL] == 0.0:
        if st[S_JAM] == 1.0:
            dj = hk[h, H_DJAM]
            y = min(d, dj) * ta
            f[2] += kb * y * (mu + ta) / (1.0 - mu * ta)
            if d > dj:  # jammed: a stiff, damped stop
                f[2] += max(p[P_KJAM] * min(d - dj, _MAX_PEN) - p[P_CC] * vz, 0.0)
            f[0] += inward * kb * y
            return
        if d >= drel:
            hk[h, H_REL] = 1.0
            hk[h, H_TREL] = t
        else:
            pb = kb * max(d, 0.0) * ta
            w_down = pb * (mu + ta) / (1.0 - mu * ta)
            w_up = pb * (ta - mu) / (1.0 + mu * ta)
            s = math.tanh(-vz / _v_eps(p, 0.5 * (w_down - w_up)))
            w = 0.5 * (w_down + w_up) + 0.5 * s * (w_down - w_up)
            if pb > 0.0:  # the ramp contact is damped like the other contacts
                w = max(w - p[P_CC] * vz, 0.0)
            f[2] += w
            f[0] += inward * pb
            return
    # released: ringing, retention, seat
    tau = t - hk[h, H_TREL]
    wn = math.sqrt(kb / p[P_BMASS])
    zeta = min(p[P_BZETA], 0.99)
    decay = math.exp(-zeta * wn * tau)
    if decay > 1e-4:
        f[0] += inward * kb * ymax * decay * math.cos(wn * math.sqrt(1.0 - zeta * zeta) * tau)
    if d < drel:
        y = (drel - d) * tr
        if y >= ymax:  # pulled back over the undercut: the hook is on its ramp again
            hk[h, H_REL] = 0.0
            return
        den = 1.0 - mu * tr
        w = kb * y * (mu + tr) / den if den > 0.05 else p[P_KC] * min(drel - d, _MAX_PEN)
        f[2] -= w
        f[0] += inward * kb * y
    pen = d - drel - p[P_GAP]
    if pen > 0.0:
        fn = max(p[P_KSEAT] * min(pen, _MAX_PEN) - p[P_CSEAT] * vz, 0.0)
        f[2] += fn
        eps = _v_eps(p, p[P_MUSEAT] * fn)
        scale = p[P_MUSEAT] * fn / math.sqrt(vh[0] * vh[0] + vh[1] * vh[1] + eps * eps)
        f[0] -= scale * vh[0]
        f[1] -= scale * vh[1]


@njit(cache=True)
def _surface_force(p, ex, ey, r, height, vh, f):
    """Penalty contact of a free hook with the female top: the slot's edge at the rim (a tilted
    hook over its slot), the lead-in funnel or the plateau.

    Where the funnel meets the rim (u = r - capture = 0) the surface has a valley. A hook below
    both faces is pushed out towards the nearest free point: straight up over the rim (u <= 0),
    normal to the funnel (u > 0, u + height >= 0), or towards the valley's edge in between, its
    normal turning from vertical to 45 deg. Penetration and normal are continuous there: chosen
    face by face instead, a hook resting at the capture radius switched faces every physics
    step and the sensed force jumped by several newtons at the physics rate."""
    cap, cham = p[P_CAP], p[P_CHAM]
    nx, ny, nz, pen = 0.0, 0.0, 1.0, 0.0
    u = r - cap
    if u <= 0.0:
        pen = -height
    elif u < cham:
        if u + height >= 0.0:
            s = 1.0 / math.sqrt(2.0)
            nx, ny, nz = -ex / r * s, -ey / r * s, s
            pen = (u - height) * s
        else:   # under the valley's edge: pushed out towards it
            pen = math.sqrt(u * u + height * height)
            nx, ny, nz = -ex / r * (u / pen), -ey / r * (u / pen), -height / pen
    elif r < p[P_TOPR]:
        pen = cham - height
    if pen <= 0.0:
        return
    vn = vh[0] * nx + vh[1] * ny + vh[2] * nz
    fn = max(p[P_KC] * min(pen, _MAX_PEN) - p[P_CC] * vn, 0.0)
    tx, ty, tz = vh[0] - vn * nx, vh[1] - vn * ny, vh[2] - vn * nz
    eps = _v_eps(p, p[P_MU] * fn)
    scale = p[P_MU] * fn / math.sqrt(tx * tx + ty * ty + tz * tz + eps * eps)
    f[0] += fn * nx - scale * tx
    f[1] += fn * ny - scale * ty
    f[2] += fn * nz - scale * tz


@njit(cache=True)
def _physics_step(st, hk, p, dt, rot, fsum, msum, f, vh, shake):
    t = st[S_T]
    kind = st[S_KIND]
    armed = t >= p[P_FROM]
    _servo(st, p, dt)
    _rotation(st[S_REF + 3], st[S_REF + 4], st[S_REF + 5], rot)
    wx, wy, wz = st[S_REFV + 3], st[S_REFV + 4], st[S_REFV + 5]  # small-angle body rate
    sbx = st[S_X] + rot[0, 0] * _SX + rot[0, 1] * _SY + rot[0, 2] * _SZ
    sby = st[S_X + 1] + rot[1, 0] * _SX + rot[1, 1] * _SY + rot[1, 2] * _SZ
    sbz = st[S_X + 2] + rot[2, 0] * _SX + rot[2, 1] * _SY + rot[2, 2] * _SZ
    ox, oy, oz = _FX + p[P_FEMX], _FY + p[P_FEMX + 1], _FZ + p[P_FEMX + 2]
    for i in range(3):
        fsum[i] = 0.0
        msum[i] = 0.0
    present = st[S_PRESENT] > 0.5
    upright = rot[2, 2] >= math.cos(p[P_TILT])
    all_engaged, min_depth = True, 1e9
    if present:
        for h in range(4):
            hx = 0.0 if h < 2 else -p[P_WIDTH]
            hy = p[P_SNAPY] if h % 2 == 0 else -p[P_SNAPY]
            hz = st[S_SLIP]
            rx = rot[0, 0] * hx + rot[0, 1] * hy + rot[0, 2] * hz
            ry = rot[1, 0] * hx + rot[1, 1] * hy + rot[1, 2] * hz
            rz = rot[2, 0] * hx + rot[2, 1] * hy + rot[2, 2] * hz
            pbx, pby, pbz = st[S_X] + rx, st[S_X + 1] + ry, st[S_X + 2] + rz
            vh[0] = st[S_V] + wy * rz - wz * ry
            vh[1] = st[S_V + 1] + wz * rx - wx * rz
            vh[2] = st[S_V + 2] + wx * ry - wy * rx
            ex, ey = pbx - ox - hx, pby - oy - hy
            r = math.sqrt(ex * ex + ey * ey)
            d = oz - pbz
            f[0] = 0.0
            f[1] = 0.0
            f[2] = 0.0
            if hk[h, H_ENG] == 0.0 and r <= p[P_CAP] and d >= 0.0 and upright:
                hk[h, H_ENG] = 1.0
            if hk[h, H_ENG] == 1.0 and d < 0.0 and hk[h, H_REL] == 0.0:
                hk[h, H_ENG] = 0.0
            if hk[h, H_ENG] == 1.0:
                _engaged_force(st, hk, h, p, ex, ey, r, d, vh, t, f)
            else:
                _surface_force(p, ex, ey, r, -d, vh, f)
            if hk[h, H_ENG] == 0.0 or hk[h, H_REL] == 1.0:
                all_engaged = False
            min_depth = min(min_depth, d)
            fsum[0] += f[0]
            fsum[1] += f[1]
            fsum[2] += f[2]
            ax, ay, az = pbx - sbx, pby - sby, pbz - sbz
            msum[0] += ay * f[2] - az * f[1]
            msum[1] += az * f[0] - ax * f[2]
            msum[2] += ax * f[1] - ay * f[0]
        if (fsum[0] != 0.0 or fsum[1] != 0.0 or fsum[2] != 0.0) and st[S_CONTACT] < 0.0:
            st[S_CONTACT] = t
            if kind == 1.0 and armed and st[S_ONSET] < 0.0:
                st[S_ONSET] = t
        # the gripper: axial load along tool z
        fax = fsum[0] * rot[0, 2] + fsum[1] * rot[1, 2] + fsum[2] * rot[2, 2]
        grip = p[P_GRIP] if armed else 1e12
        if abs(fax) > grip:
            excess = abs(fax) - grip
            st[S_SLIP] += (excess if fax > 0 else -excess) / p[P_CSLIP] * dt
            if kind == 5.0 and st[S_ONSET] < 0.0:
                st[S_ONSET] = t
            if abs(st[S_SLIP]) > p[P_MAXSLIP]:
                st[S_PRESENT] = 0.0
    # wedging: jams once every hook is on its ramp deep enough, clears when all are withdrawn
    if kind == 2.0 and present:
        if st[S_JAM] == 0.0 and armed and all_engaged and p[P_JAMD] > 0.0 and min_depth >= p[P_JAMD]:
            st[S_JAM] = 1.0
            for h in range(4):
                hk[h, H_DJAM] = min_depth
            if st[S_ONSET] < 0.0:
                st[S_ONSET] = t
        elif st[S_JAM] == 1.0 and hk[0, H_ENG] + hk[1, H_ENG] + hk[2, H_ENG] + hk[3, H_ENG] == 0.0:
            st[S_JAM] = 2.0
    if kind == 3.0 and armed and st[S_ONSET] < 0.0 and st[S_X + 2] <= oz:
        st[S_ONSET] = t
    # impact on the tool (half sine), at the tool's centre of mass
    cfx, cfy, cfz = 0.0, 0.0, 0.0
    t0 = p[P_FROM]
    if p[P_CF] > 0.0 and t0 <= t < t0 + p[P_CDUR]:
        a = p[P_CF] * math.sin(math.pi * (t - t0) / p[P_CDUR])
        cfx, cfy, cfz = a * p[P_CDIR], a * p[P_CDIR + 1], a * p[P_CDIR + 2]
        if kind == 4.0 and st[S_ONSET] < 0.0:
            st[S_ONSET] = t
    # compliant TCP translation, hanging from the reference carried by the structural mode
    acc = np.empty(3)
    extf = (fsum[0] + cfx, fsum[1] + cfy, fsum[2] + cfz)
    q, qv, load = st[S_Q], st[S_QV], 0.0
    for i in range(3):
        k, c = (p[P_KAL], p[P_CAL]) if i < 2 else (p[P_KA], p[P_CA])
        u = p[P_MDIR + i]
        spring = (k * (st[S_REF + i] + u * q - st[S_X + i])
                  + c * (st[S_REFV + i] + u * qv - st[S_V + i]))
        load -= u * spring
        acc[i] = (spring + extf[i]) / p[P_MA]
        st[S_V + i] += acc[i] * dt
        st[S_X + i] += st[S_V + i] * dt
    wn = 2.0 * math.pi * p[P_MF]
    force = load + p[P_MEXC] * math.sqrt(p[P_PHZ]) * shake
    st[S_QV] += (force / p[P_MM] - wn * wn * q - 2.0 * p[P_MZETA] * wn * qv) * dt
    st[S_Q] += st[S_QV] * dt
    # sensor wrench: contact + impact + weight - inertia of the tool below the sensor
    mt = p[P_MT] + (p[P_PMASS] if st[S_PRESENT] > 0.5 else 0.0)
    bx = extf[0] - mt * acc[0]
    by = extf[1] - mt * acc[1]
    bz = extf[2] - mt * acc[2] - mt * _G
    cx = rot[0, 0] * (_CX - _SX) + rot[0, 1] * (_CY - _SY) + rot[0, 2] * (_CZ - _SZ)
    cy = rot[1, 0] * (_CX - _SX) + rot[1, 1] * (_CY - _SY) + rot[1, 2] * (_CZ - _SZ)
    cz = rot[2, 0] * (_CX - _SX) + rot[2, 1] * (_CY - _SY) + rot[2, 2] * (_CZ - _SZ)
    gx, gy, gz = bx - fsum[0], by - fsum[1], bz - fsum[2]  # forces applied at the centre of mass
    mx = msum[0] + cy * gz - cz * gy
    my = msum[1] + cz * gx - cx * gz
    mz = msum[2] + cx * gy - cy * gx
    for i in range(3):
        st[S_RAW + i] = rot[0, i] * bx + rot[1, i] * by + rot[2, i] * bz
        st[S_RAW + 3 + i] = rot[0, i] * mx + rot[1, i] * my + rot[2, i] * mz


@njit(cache=True)
def advance(st, hk, p, noise):
    """Run len(noise) sensor ticks; noise is standard normal (n, 7), scaled here: columns 0..5
    the sensor's white noise, column 6 the structure's white force (read at physics steps)."""
    ratio = int(round(p[P_SHZ] / p[P_PHZ]))
    dt = 1.0 / p[P_PHZ]
    alpha = 1.0 - math.exp(-2.0 * math.pi * p[P_FHZ] / p[P_SHZ])
    rot = np.empty((3, 3))
    fsum, msum, f, vh = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for k in range(noise.shape[0]):
        if int(st[S_TICK]) % ratio == 0:
            _physics_step(st, hk, p, dt, rot, fsum, msum, f, vh, noise[k, 6])
        st[S_TICK] += 1.0
        st[S_T] = st[S_TICK] / p[P_SHZ]
        for i in range(6):
            sd = p[P_NF] if i < 3 else p[P_NT]
            st[S_FILT + i] += alpha * (st[S_RAW + i] + sd * noise[k, i] - st[S_FILT + i])


# sensor read-out layout (`sens` array): bias, drift sd per sqrt(s), full scales, tare offset
# (counts), last counts, saturated-sample counter
R_BIAS, R_DRIFT, R_FS, R_OFFSET, R_LAST, R_SAT, R_N = 0, 6, 12, 18, 24, 30, 31
COUNTS = 16384
STATUS_SATURATED = 0x1


@njit(cache=True)
def period(st, hk, p, noise, k0, n, sens, dt_period, ws_lo, ws_hi, out):
    """One control period: `n` ticks from noise row k0, then the JR3 read-out into `out` (6,).

    Noise rows have 13 columns: 7 for each tick (`advance`), and the first row's last 6 drive
    the bias drift. Returns the status flags."""
    advance(st, hk, p, noise[k0:k0 + n, :7])
    for i in range(6):  # the servo reference stays in the workspace even under twist commands
        st[S_REF + i] = _clip(st[S_REF + i], ws_lo[i], ws_hi[i])
    status = 0
    sq = math.sqrt(dt_period)
    for i in range(6):
        sens[R_BIAS + i] += sens[R_DRIFT + i] * sq * noise[k0, 7 + i]
        fs = sens[R_FS + i]
        c = float(round((st[S_FILT + i] + sens[R_BIAS + i]) / fs * COUNTS))
        if c > COUNTS or c < -COUNTS:
            c = _clip(c, -COUNTS, COUNTS)
            status |= STATUS_SATURATED
        sens[R_LAST + i] = c
        out[i] = (c - sens[R_OFFSET + i]) * fs / COUNTS
    if status:
        sens[R_SAT] += 1.0
    return status


@njit(cache=True)
def set_command(st, v, mode, lo, hi):
    """Store a pose (mode 0) or twist (mode 1) command clipped to [lo, hi]; returns -1 (and
    stores nothing) if a value is not finite, else 1 if anything was clipped, 0 if not."""
    for i in range(6):
        if not math.isfinite(v[i]):
            return -1
    clipped = 0
    for i in range(6):
        c = _clip(v[i], lo[i], hi[i])
        if c != v[i]:
            clipped = 1
        st[S_CMD + i] = c
    st[S_MODE] = mode
    return clipped
