"""The simulated robot's per-period read-out in a few compiled calls (MujocoRobot._measure).

Each piece replaces numpy / MuJoCo-binding calls on small arrays and keeps what it replaces
as its specification (the tests compare them):
- `PeriodNoise.generator(t)`: the period's generator, equal to np.random.default_rng([seed, t])
  (same stream), without SeedSequence's Python-level mixing (~13 us per period): the
  SeedSequence hash (numpy's bit_generator, after M. O'Neill's seed_seq_fe) and the PCG64
  seeding (on 16-bit limbs; `pcg64_state` on Python ints is its specification) are compiled
  and written into one Generator's state struct each period (its layout checked against
  PCG64.state when the object is made; PCG64.state is set where it does not check out).
- `contact_wrenches`: mujoco.mj_contactForce of every contact (one binding call each; the
  pyramidal or elliptic cone decoded from efc_force as MuJoCo does) rotated to the world by
  `contact_wrenches_W`; `contact_arrays`: with it, the rest of the contact snapshot.
- `robot_readout`: the joint, IMU and base read-outs of RobotIndex (`imu`, `base_pose`,
  `base_velocity`) with the period's noise, as MujocoRobot._measure composes them.
No fastmath: the results equal the specifications' to rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# numpy.random.SeedSequence's constants (pool size 4).
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_M32 = 0xFFFFFFFF
# PCG64's 128-bit LCG multiplier.
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_M128 = (1 << 128) - 1


@njit(cache=True, inline="always")
def _hashmix(value, h):
    """SeedSequence's hashmix on 32-bit words held in int64 (products wrap; the low 32 bits
    are the uint32 arithmetic's)."""
    value = (value ^ h) & _M32
    h = (h * _MULT_A) & _M32
    value = (value * h) & _M32
    return value ^ (value >> 16), h


@njit(cache=True, inline="always")
def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & _M32
    return r ^ (r >> 16)


@njit(cache=True)
def seed_sequence_words(entropy):
    """numpy SeedSequence(entropy).generate_state(8, np.uint32) for the uint32 entropy words
    (int64 (n,) in [0, 2^32)), pool size 4, no spawn key: (8,) int64."""
    pool = np.zeros(4, np.int64)
    h = np.int64(_INIT_A)
    n = entropy.shape[0]
    for i in range(4):
        pool[i], h = _hashmix(entropy[i] if i < n else 0, h)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                v, h = _hashmix(pool[i_src], h)
                pool[i_dst] = _mix(pool[i_dst], v)
    for i_src in range(4, n):
        for i_dst in range(4):
            v, h = _hashmix(entropy[i_src], h)
            pool[i_dst] = _mix(pool[i_dst], v)
    return _generate_state(pool)


@njit(cache=True)
def period_seed_words(seed_words, t):
    """seed_sequence_words of [seed, t] for 0 <= t < 2^32 (one entropy word), seed_words
    the seed's words: without building the entropy array in Python."""
    n = seed_words.shape[0]
    entropy = np.empty(n + 1, np.int64)
    entropy[:n] = seed_words
    entropy[n] = t
    return seed_sequence_words(entropy)


@njit(cache=True, inline="always")
def _generate_state(pool):
    out = np.empty(8, np.int64)
    hb = np.int64(_INIT_B)
    for i in range(8):
        v = (pool[i % 4] ^ hb) & _M32
        hb = (hb * _MULT_B) & _M32
        v = (v * hb) & _M32
        out[i] = v ^ (v >> 16)
    return out


@njit(cache=True)
def same_values(a, b) -> bool:
    """a == b element by element (same length; NaN differs), without np.array_equal's
    Python-level checks."""
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


def _words(n: int) -> list[int]:
    """SeedSequence's uint32 words of a non-negative int (least significant first)."""
    if n == 0:
        return [0]
    words = []
    while n > 0:
        words.append(n & _M32)
        n >>= 32
    return words


def pcg64_state(words: np.ndarray) -> tuple[int, int]:
    """(state, inc) of PCG64 seeded by a SeedSequence whose generate_state(8, uint32) is
    `words` (numpy's pcg64_set_seed: seed = words 0-3, inc = words 4-7 as two uint64 each,
    high word first)."""
    w = words.tolist()
    # uint64 j = words 2j (low) and 2j + 1 (high); the 128-bit values: uint64 0 / 2 high.
    initstate = (w[1] << 96) | (w[0] << 64) | (w[3] << 32) | w[2]
    initseq = (w[5] << 96) | (w[4] << 64) | (w[7] << 32) | w[6]
    inc = ((initseq << 1) | 1) & _M128
    state = (inc + initstate) & _M128  # state 0, one step (0 * mult + inc), + initstate
    return (state * _PCG_MULT + inc) & _M128, inc


_PCG_MULT_LIMBS = np.array([(_PCG_MULT >> (16 * i)) & 0xFFFF for i in range(8)], np.int64)


@njit(cache=True, inline="always")
def _carry(r):
    """Normalize 16-bit limbs (int64, little end first) mod 2^128."""
    c = 0
    for i in range(8):
        v = r[i] + c
        r[i] = v & 0xFFFF
        c = v >> 16


@njit(cache=True)
def pcg64_raw_state(words, mult, out):
    """`pcg64_state` of generate_state's words (8,) into out (4,) int64 = the uint64 words
    [state low, state high, inc low, inc high] of numpy's pcg64 state struct, computed on
    16-bit limbs (128-bit arithmetic mod 2^128); mult: the multiplier's limbs."""
    # 128-bit value: uint64 0 (words 0 low, 1 high) is the high half, uint64 1 the low one.
    s = np.empty(8, np.int64)
    q = np.empty(8, np.int64)
    for j, (lo, hi) in enumerate(((2, 3), (0, 1))):
        s[4 * j], s[4 * j + 1] = words[lo] & 0xFFFF, words[lo] >> 16
        s[4 * j + 2], s[4 * j + 3] = words[hi] & 0xFFFF, words[hi] >> 16
        q[4 * j], q[4 * j + 1] = words[lo + 4] & 0xFFFF, words[lo + 4] >> 16
        q[4 * j + 2], q[4 * j + 3] = words[hi + 4] & 0xFFFF, words[hi + 4] >> 16
    inc = np.empty(8, np.int64)
    for i in range(8):  # inc = (initseq << 1) | 1
        inc[i] = ((q[i] << 1) & 0xFFFF) | (q[i - 1] >> 15 if i > 0 else 1)
    a = np.empty(8, np.int64)
    for i in range(8):  # state = inc + initstate (one step from 0, then + initstate)
        a[i] = inc[i] + s[i]
    _carry(a)
    r = np.zeros(8, np.int64)
    for i in range(8):  # state * mult + inc
        for j in range(8 - i):
            r[i + j] += a[i] * mult[j]
        _carry(r)
    for i in range(8):
        r[i] += inc[i]
    _carry(r)
    for k, limbs in enumerate((r, inc)):
        for h in range(2):
            b = 4 * h
            out[2 * k + h] = (limbs[b] | (limbs[b + 1] << 16) | (limbs[b + 2] << 32)
                              | (limbs[b + 3] << 48))


def _raw_state_view(bits: np.random.PCG64):
    """(int64 (4,) view of the generator's 128-bit state and increment, int32 (2,) view of
    has_uint32 / uinteger) in numpy's pcg64 state struct, or None where the layout is not
    the one checked here (then the state is set through PCG64.state)."""
    import ctypes

    try:
        address = bits.ctypes.state_address
        pcg = ctypes.c_void_p.from_address(address).value
        words = np.ctypeslib.as_array((ctypes.c_int64 * 4).from_address(pcg))
        flags = np.ctypeslib.as_array((ctypes.c_int32 * 2).from_address(address + 8))
    except (AttributeError, TypeError, ValueError):
        return None
    for t in (0, 7, 2**31 + 5):  # the layout check: what PCG64.state reads back
        expected = np.random.PCG64(np.random.SeedSequence([12345, t])).state["state"]
        pcg64_raw_state(seed_sequence_words(np.array([12345, t], np.int64)),
                        _PCG_MULT_LIMBS, words)
        flags[:] = 0
        if bits.state["state"] != expected:
            return None
    return words, flags


class PeriodNoise:
    """The reproducible generator of each control period: generator(t) draws what
    np.random.default_rng([seed, t]) draws. One Generator, reseeded at each call: use it
    before the next call (MujocoRobot draws all of a period's noise in _measure)."""

    def __init__(self, seed: int):
        self.seed = seed
        self._bits = np.random.PCG64(0)
        self._generator = np.random.Generator(self._bits)
        self._seed_words = _words(seed) if isinstance(seed, int | np.integer) and seed >= 0 \
            else None
        self._seed_array = np.array(self._seed_words or [0], dtype=np.int64)
        self._state = {"bit_generator": "PCG64", "state": {"state": 0, "inc": 0},
                       "has_uint32": 0, "uinteger": 0}
        # The state is written into the generator's C struct by a kernel where its layout
        # checks out (one call per period), else set through PCG64.state.
        self._raw = _raw_state_view(self._bits)
        self.generator(0)  # compile now, not at a tick

    def generator(self, t: int) -> np.random.Generator:
        if self._seed_words is None or not t >= 0:
            return np.random.default_rng([self.seed, t])  # the specification (and its errors)
        if t <= _M32:
            words = period_seed_words(self._seed_array, t)
        else:
            words = seed_sequence_words(np.array(self._seed_words + _words(int(t)), np.int64))
        if self._raw is not None:
            pcg64_raw_state(words, _PCG_MULT_LIMBS, self._raw[0])
            self._raw[1][:] = 0  # has_uint32, uinteger
            return self._generator
        state, inc = pcg64_state(words)
        self._state["state"] = {"state": state, "inc": inc}
        self._bits.state = self._state
        return self._generator


@njit(cache=True, error_model="numpy")
def contact_wrenches_W(frame, F_C):
    """(k,6) [torque; force] in W of the contact-frame wrenches F_C (k,6) [force; torque]
    (mj_contactForce's order); frame (k,9): each contact frame's axes as rows (MuJoCo's
    contact.frame), so x_W = frame^T x_C."""
    k = F_C.shape[0]
    out = np.empty((k, 6))
    for i in range(k):
        for j in range(3):
            f = 0.0
            t = 0.0
            for a in range(3):
                f += frame[i, 3 * a + j] * F_C[i, a]
                t += frame[i, 3 * a + j] * F_C[i, 3 + a]
            out[i, j] = t
            out[i, 3 + j] = f
    return out


@njit(cache=True, error_model="numpy")
def contact_wrenches(efc_force, efc_address, dim, friction, frame, pyramidal):
    """(k,6) [torque; force] in W on geom2's body of the k contacts (MjData.contact fields:
    efc_address (k,), dim (k,), friction (k,5), frame (k,9); efc_force (nefc,)): what
    mj_contactForce gives per contact (0 for a contact without constraint rows), rotated by
    contact_wrenches_W. pyramidal: the model's cone (mjCONE_PYRAMIDAL)."""
    k = efc_address.shape[0]
    F_C = np.zeros((k, 6))
    for i in range(k):
        a = efc_address[i]
        if a < 0:
            continue
        n = dim[i]
        if not pyramidal:
            for j in range(n):
                F_C[i, j] = efc_force[a + j]
        elif n == 1:
            F_C[i, 0] = efc_force[a]
        else:
            s = 0.0
            for j in range(2 * (n - 1)):
                s += efc_force[a + j]
            F_C[i, 0] = s
            for j in range(n - 1):
                F_C[i, j + 1] = (efc_force[a + 2 * j] - efc_force[a + 2 * j + 1]) * friction[i, j]
    return contact_wrenches_W(frame, F_C)


@njit(cache=True, error_model="numpy")
def contact_arrays(geom, pos, frame, efc_address, dim, friction, efc_force, geom_bodyid,
                   pyramidal):
    """The contact snapshot's arrays from MjData.contact's fields (k contacts): geom1, geom2,
    body1, body2 (k,) int64, p_W (k,3) and F_2_W (k,6) (`contact_wrenches`)."""
    k = dim.shape[0]
    g1, g2 = np.empty(k, np.int64), np.empty(k, np.int64)
    b1, b2 = np.empty(k, np.int64), np.empty(k, np.int64)
    p = np.empty((k, 3))
    for i in range(k):
        g1[i], g2[i] = geom[i, 0], geom[i, 1]
        b1[i], b2[i] = geom_bodyid[g1[i]], geom_bodyid[g2[i]]
        for r in range(3):
            p[i, r] = pos[i, r]
    return g1, g2, b1, b2, p, contact_wrenches(efc_force, efc_address, dim, friction, frame,
                                               pyramidal)


@njit(cache=True, error_model="numpy")
def robot_readout(qpos, qvel, qpos_adr, dof_adr, base_q0, base_v0, xmat_base, com, quat,
                  sensordata, gyro0, accel0, imu_sum, samples, gyro_bias, z, stds, offsets,
                  out):
    """Joint positions / velocities (32 each), IMU (10), base pose (7), base velocity (6) and
    CoM (3) into `out` at offsets (6,) in that order.

    qpos, qvel, sensordata: MjData's; qpos_adr, dof_adr (32,): the joints' addresses;
    base_q0, base_v0: the free joint's first qpos / dof address; xmat_base (9,): the base's
    xmat; com (3,): its subtree CoM; quat (4,): mju_mat2Quat of the IMU site (w >= 0 made
    here); gyro0 / accel0: the sensors' sensordata addresses; imu_sum (6,): the sum of
    `samples` earlier gyro + accelerometer samples of the period, averaged in when samples
    > 0; gyro_bias (3,); z: the period's standard normal draws, [joint q (32), joint qd (32),
    gyro (3), accel (3), ...] scaled by stds (4,) (Generator.normal(0, std) = 0 + std z).
    """
    jq, jv, imu, bp, bv, c = offsets[0], offsets[1], offsets[2], offsets[3], offsets[4], \
        offsets[5]
    nj = qpos_adr.shape[0]
    for j in range(nj):
        out[jq + j] = qpos[qpos_adr[j]] + (0.0 + stds[0] * z[j])
        out[jv + j] = qvel[dof_adr[j]] + (0.0 + stds[1] * z[nj + j])
    for j in range(4):  # the convention of conventions.matrix_to_quat_wxyz: w >= 0
        out[imu + j] = -quat[j] if quat[0] < 0.0 else quat[j]
    for j in range(3):
        g, a = sensordata[gyro0 + j], sensordata[accel0 + j]
        if samples > 0:
            g = (g + imu_sum[j]) / (samples + 1)
            a = (a + imu_sum[3 + j]) / (samples + 1)
        out[imu + 4 + j] = g + (gyro_bias[j] + (0.0 + stds[2] * z[2 * nj + j]))
        out[imu + 7 + j] = a + (0.0 + stds[3] * z[2 * nj + 3 + j])
    for j in range(7):  # MuJoCo's free-joint qpos is the true_base_pose layout [p, wxyz]
        out[bp + j] = qpos[base_q0 + j]
    w0, w1, w2 = qvel[base_v0 + 3], qvel[base_v0 + 4], qvel[base_v0 + 5]
    for r in range(3):  # [R_WB w_B, v_W]
        out[bv + r] = xmat_base[3 * r] * w0 + xmat_base[3 * r + 1] * w1 + xmat_base[3 * r + 2] * w2
        out[bv + 3 + r] = qvel[base_v0 + r]
        out[c + r] = com[r]


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels with a tick's argument types."""
    seed_sequence_words(np.zeros(2, np.int64))
    period_seed_words(np.zeros(1, np.int64), 0)
    # The forwarded state is kept writeable; the state it is compared with may come read-only
    # (a Context's vector): both signatures.
    read_only = np.zeros(2)
    read_only.flags.writeable = False
    same_values(np.zeros(2), np.zeros(2))
    same_values(np.zeros(2), read_only)
    # MjData.contact's fields are strided views of its struct array (numba layout "A"), C
    # contiguous with one contact or none: both layouts, both cones.
    for k, step in ((1, 1), (2, 3)):
        frame, friction = np.zeros((k, 9 * step))[:, ::step], np.ones((k, 5 * step))[:, ::step]
        i32 = np.zeros(k * step, np.int32)[::step]
        geom = np.zeros((k, 2 * step), np.int32)[:, ::step]
        pos = np.zeros((k, 3 * step))[:, ::step]
        for pyramidal in (True, False):
            contact_wrenches(np.zeros(8), i32, i32 + 3, friction, frame, pyramidal)
            contact_arrays(geom, pos, frame, i32, i32 + 3, friction, np.zeros(8),
                           np.zeros(2, np.int32), pyramidal)
    robot_readout(np.zeros(9), np.zeros(8), np.zeros(1, np.int64), np.zeros(1, np.int64), 0, 0,
                  np.eye(3).ravel(), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(6), 0, 3,
                  np.zeros(6), 0, np.zeros(3), np.zeros(8), np.zeros(4),
                  np.zeros(6, np.int64), np.zeros(80))
