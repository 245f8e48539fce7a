"""Twin of ``rust/src/sim``: the closed-loop step loop in plain NumPy.

Same algorithm as the Rust kernel (see its module docs and
:func:`smartbeam_rs.simulate`), independent code:

* ZOH maps from ``scipy.linalg.expm`` of the augmented matrix ``h[[A, B], [0, 0]]``;
  RK4 by its four stages, evaluated every step;
* the load sample of step ``k`` is the last ``j`` with ``t_j <= k·h + 1e-6·h``;
* noise ``n = (relative·|Cx| + absolute)·r`` with ``r`` from xoshiro256** seeded by
  splitmix64, reimplemented here with Python integers (bit for bit).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

_MASK = (1 << 64) - 1


def _rotl(x: int, k: int) -> int:
    return ((x << k) | (x >> (64 - k))) & _MASK


class Xoshiro256:
    """xoshiro256** (Blackman & Vigna), state from four splitmix64 outputs of the seed."""

    def __init__(self, seed: int):
        z = seed & _MASK
        state = []
        for _ in range(4):
            z = (z + 0x9E3779B97F4A7C15) & _MASK
            x = z
            x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
            x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
            state.append(x ^ (x >> 31))
        self.s = state

    def next_u64(self) -> int:
        s = self.s
        result = (_rotl((s[1] * 5) & _MASK, 7) * 9) & _MASK
        t = (s[1] << 17) & _MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = _rotl(s[3], 45)
        return result

    def uniform_pm1(self) -> float:
        """A draw in [-1, 1): ``2·(next >> 11)·2⁻⁵³ − 1``."""
        return 2.0 * ((self.next_u64() >> 11) * (1.0 / 9007199254740992.0)) - 1.0

    def noise(self, y, noise) -> np.ndarray:
        """The measurement noise on ``y`` (Rust's ``Xoshiro256::noise``): ``(r|yᵢ| + a)·uᵢ``
        for ``noise = (r, a, seed)``, one draw ``uᵢ`` per measurement in order."""
        return np.array([(noise[0] * abs(yi) + noise[1]) * self.uniform_pm1() for yi in y])


def load_in_force(load_t, j: int, step: int, dt: float) -> int:
    """The load sample in force at ``step`` (Rust's ``Load::in_force``), searched from sample
    ``j`` on: the last whose time is at most ``step·dt`` (within ``1e-6·dt``)."""
    while j + 1 < load_t.size and load_t[j + 1] <= step * dt + 1e-6 * dt:
        j += 1
    return j


def uniform_stream(seed: int, count: int) -> np.ndarray:
    """The first ``count`` draws of the stream of ``seed``."""
    rng = Xoshiro256(seed)
    return np.array([rng.uniform_pm1() for _ in range(count)])


def zoh(A, B, dt):
    """``(Φ, Γ)`` with ``expm(dt·[[A, B], [0, 0]]) = [[Φ, Γ], [0, I]]``.

    The exponential is taken of the balanced matrix ``M_b = T⁻¹ M T`` (diagonal ``T``,
    powers of two) and mapped back, ``expm(M) = T expm(M_b) T⁻¹``: controllers with poles
    far beyond ``1/dt`` (a weight's roll-off at ``-3e8`` rad/s, say) otherwise lose ten
    digits in ``expm`` of the raw, badly scaled ``M``.
    """
    n, r = B.shape
    aug = np.zeros((n + r, n + r))
    aug[:n, :n] = A * dt
    aug[:n, n:] = B * dt
    balanced, T = scipy.linalg.matrix_balance(aug, permute=False)
    t = np.diag(T)
    e = scipy.linalg.expm(balanced) * t[:, None] / t[None, :]
    return e[:n, :n], e[:n, n:]


def simulate(
    A,
    B,
    G,
    C,
    AK,
    BK,
    CK,
    DK,
    load_t,
    load_forces,
    n_steps,
    dt,
    v_max,
    method="zoh",
    noise=None,
    x0=None,
):
    """Run the loop for ``n_steps`` steps; every sample ``k = 0..n_steps``.

    Parameters
    ----------
    A, B, G, C : ndarray
        Plant.
    AK, BK, CK, DK : ndarray
        Controller (``AK`` 0×0 for a static gain).
    load_t, load_forces : ndarray
        Load samples, held.
    n_steps : int
    dt : float
    v_max : ndarray, shape (m,)
        Saturation limits (``inf`` for none).
    method : {"zoh", "rk4"}
    noise : (relative, absolute, seed), optional
    x0 : ndarray, optional

    Returns
    -------
    dict
        ``x`` (n_steps+1, n), ``xk`` (n_steps+1, k), ``u`` (n_steps+1, m),
        ``y`` (n_steps+1, p).
    """
    A, B, G, C = (np.asarray(a, dtype=float) for a in (A, B, G, C))
    AK, BK, CK, DK = (np.asarray(a, dtype=float) for a in (AK, BK, CK, DK))
    n, m, k, p = A.shape[0], B.shape[1], AK.shape[0], C.shape[0]
    load_t = np.asarray(load_t, dtype=float)
    load_forces = np.asarray(load_forces, dtype=float)
    if method == "zoh":
        phi, gamma = zoh(A, np.hstack([B, G]), dt)
        phik, gammak = zoh(AK, BK, dt) if k else (np.zeros((0, 0)), np.zeros((0, p)))
    rng = Xoshiro256(noise[2]) if noise is not None else None
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    xk = np.zeros(k)
    out = {name: np.zeros((n_steps + 1, w)) for name, w in (("x", n), ("xk", k), ("u", m), ("y", p))}
    j = 0
    for step in range(n_steps + 1):
        j = load_in_force(load_t, j, step, dt)
        d = load_forces[j]
        y = C @ x
        if rng is not None:
            y = y + rng.noise(y, noise)
        u = np.clip(CK @ xk + DK @ y, -v_max, v_max)
        out["x"][step], out["xk"][step], out["u"][step], out["y"][step] = x, xk, u, y
        if step == n_steps:
            break
        if method == "zoh":
            x = phi @ x + gamma @ np.concatenate([u, d])
            xk = phik @ xk + gammak @ y
        else:
            x = _rk4(A, B @ u + G @ d, x, dt)
            xk = _rk4(AK, BK @ y, xk, dt)
    return out


def simulate_batch(plants, controller, metric_maps, load_t, load_forces, n_steps, dt, v_max, noise=None):
    """The metrics of :func:`smartbeam_rs.simulate_batch` by the twin's own runs (ZOH).

    Parameters
    ----------
    plants : sequence of (A, B, G, C)
    controller : (AK, BK, CK, DK)
    metric_maps : sequence of ndarray, shape (r, n)
        Rows of each plant's state whose sums of squares and peaks are kept.
    load_t, load_forces, n_steps, dt, v_max, noise
        As in :func:`simulate`.

    Returns
    -------
    dict
        ``sum_squares``, ``peak`` (n, r); ``peak_voltage`` (n, m); ``open_sum_squares``,
        ``open_peak`` (n, r): over the samples ``k = 0..n_steps`` of each closed loop and of
        its open loop (a static zero gain).
    """
    out: dict[str, list] = {
        k: [] for k in ("sum_squares", "peak", "peak_voltage", "open_sum_squares", "open_peak")
    }
    for (A, B, G, C), rows in zip(plants, metric_maps, strict=True):
        m, p = np.shape(B)[1], np.shape(C)[0]
        opened = (np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), np.zeros((m, p)))
        for prefix, K in (("", controller), ("open_", opened)):
            AK, BK, CK, DK = K
            run = simulate(A, B, G, C, AK, BK, CK, DK, load_t, load_forces, n_steps, dt, v_max, noise=noise)
            s = run["x"] @ np.asarray(rows, dtype=float).T
            out[prefix + "sum_squares"].append(np.sum(s**2, axis=0))
            out[prefix + "peak"].append(np.max(np.abs(s), axis=0))
            if not prefix:
                out["peak_voltage"].append(np.max(np.abs(run["u"]), axis=0))
    return {k: np.array(v) for k, v in out.items()}


def _rk4(M, w, z, h):
    """One classical RK4 step of ``z' = M z + w`` (``w`` held)."""
    k1 = M @ z + w
    k2 = M @ (z + h / 2 * k1) + w
    k3 = M @ (z + h / 2 * k2) + w
    k4 = M @ (z + h * k3) + w
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def quantise(values, bits: int, ranges) -> np.ndarray:
    """The ``bits``-bit two's-complement converter over ``±ranges``:
    ``q·clip(⌊v/q + ½⌋, −2^{b−1}, 2^{b−1} − 1)``, ``q = 2R/2^b``."""
    half = 2.0 ** (bits - 1)
    q = 2.0 * np.asarray(ranges, dtype=float) / (2.0 * half)
    return q * np.clip(np.floor(np.asarray(values) / q + 0.5), -half, half - 1.0)


def _floats(*arrays) -> list[np.ndarray]:
    """Each argument as a float array (the loop's matrices, the load, the limits)."""
    return [np.asarray(a, dtype=float) for a in arrays]


def simulate_sampled(
    A,
    B,
    G,
    C,
    AK,
    BK,
    CK,
    DK,
    load_t,
    load_forces,
    n_steps,
    dt,
    ratio,
    delay,
    v_max,
    adc=None,
    dac_bits=None,
    noise=None,
    x0=None,
):
    """The sampled-data loop of ``rust/src/sim/sampled.rs``: the plant by exact ZOH steps of
    ``dt``, the discrete controller ``(AK, BK, CK, DK)`` every ``ratio`` steps, its command
    applied ``delay`` controller samples later; ``adc = (bits, ranges)``, ``dac_bits`` over
    ``±v_max``.

    Returns
    -------
    dict
        ``x`` (n_steps+1, n), ``xk``, ``u`` (applied), ``y`` (held measurement), one row
        per step ``k = 0..n_steps``.
    """
    A, B, G, C, AK, BK, CK, DK, load_t, load_forces, v_max = _floats(
        A, B, G, C, AK, BK, CK, DK, load_t, load_forces, v_max
    )
    n, m, k, p = A.shape[0], B.shape[1], AK.shape[0], C.shape[0]
    phi, gamma = zoh(A, np.hstack([B, G]), dt)
    rng = Xoshiro256(noise[2]) if noise is not None else None
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    xk, y, u = np.zeros(k), np.zeros(p), np.zeros(m)
    queue = [np.zeros(m) for _ in range(delay)]
    out = {name: np.zeros((n_steps + 1, w)) for name, w in (("x", n), ("xk", k), ("u", m), ("y", p))}
    j = 0
    for step in range(n_steps + 1):
        if step % ratio == 0:
            y = C @ x
            if rng is not None:
                y = y + rng.noise(y, noise)
            if adc is not None:
                y = quantise(y, *adc)
            v = np.clip(CK @ xk + DK @ y, -v_max, v_max)
            xk = AK @ xk + BK @ y
            if dac_bits is not None:
                v = quantise(v, dac_bits, v_max)
            queue.append(v)
            u = queue.pop(0)
        out["x"][step], out["xk"][step], out["u"][step], out["y"][step] = x, xk, u, y
        if step == n_steps:
            break
        j = load_in_force(load_t, j, step, dt)
        x = phi @ x + gamma @ np.concatenate([u, load_forces[j]])
    return out


def joint_system(A, B, G, C, AK, BK, CK, DK, saturated, noisy: bool):
    r"""``(A_S, B_S)`` of ``rust/src/sim/joint.rs`` for the saturation pattern ``saturated``
    (a bool per actuator): the joint state :math:`z = [x; x_K]`, the held inputs
    :math:`[u_S; n; d]` (``n`` only when ``noisy``)."""
    k = AK.shape[0]
    free, held = ~saturated, saturated
    BF_DK, BF_CK = B[:, free] @ DK[free], B[:, free] @ CK[free]
    A_S = np.block([[A + BF_DK @ C, BF_CK], [BK @ C, AK]])
    columns = [np.vstack([B[:, held], np.zeros((k, held.sum()))])]
    if noisy:
        columns.append(np.vstack([BF_DK, BK]))
    columns.append(np.vstack([G, np.zeros((k, G.shape[1]))]))
    return A_S, np.hstack(columns)


def simulate_joint(A, B, G, C, AK, BK, CK, DK, load_t, load_forces, n_steps, dt, v_max, noise=None, x0=None):
    r"""The joint loop of ``rust/src/sim/joint.rs``: plant and continuous controller in one
    exact ZOH map per step and saturation pattern, the noise and the load held over the step.

    Returns
    -------
    dict
        ``x`` (n_steps+1, n), ``xk``, ``u`` (the saturated command at each sample), ``y``
        (the noisy measurement), one row per step ``k = 0..n_steps``.
    """
    A, B, G, C, AK, BK, CK, DK, load_t, load_forces, v_max = _floats(
        A, B, G, C, AK, BK, CK, DK, load_t, load_forces, v_max
    )
    n, m, k, p = A.shape[0], B.shape[1], AK.shape[0], C.shape[0]
    rng = Xoshiro256(noise[2]) if noise is not None else None
    z = np.zeros(n + k)
    if x0 is not None:
        z[:n] = x0
    maps: dict = {}
    out = {name: np.zeros((n_steps + 1, w)) for name, w in (("x", n), ("xk", k), ("u", m), ("y", p))}
    j = 0
    for step in range(n_steps + 1):
        y = C @ z[:n]
        drawn = np.zeros(p)
        if rng is not None:
            drawn = rng.noise(y, noise)
            y = y + drawn
        v = CK @ z[n:] + DK @ y
        saturated = (v > v_max) | (v < -v_max)
        u = np.clip(v, -v_max, v_max)
        out["x"][step], out["xk"][step], out["u"][step], out["y"][step] = z[:n], z[n:], u, y
        if step == n_steps:
            break
        j = load_in_force(load_t, j, step, dt)
        key = saturated.tobytes()
        if key not in maps:
            A_S, B_S = joint_system(A, B, G, C, AK, BK, CK, DK, saturated, rng is not None)
            maps[key] = zoh(A_S, B_S, dt)
        phi, gamma = maps[key]
        held = [u[saturated]] + ([drawn] if rng is not None else []) + [load_forces[j]]
        z = phi @ z + gamma @ np.concatenate(held)
    return out
