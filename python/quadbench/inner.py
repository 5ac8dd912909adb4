"""The built-in inner loops (Rust: `controller::inner`), for an outer loop that would rather not
write a mixer: collective thrust and body rates, or collective thrust and an attitude, to each
rotor's speed, published at the rotor-speed command level.

- Rates: M = I K_w (w_d - w) + w x I w.
- Attitude (Lee, Leok and McClamroch 2010, as RotorPy's SE3Control closes it):
  e_R = 1/2 (R_d^T R - R^T R_d)^v, M = I (-K_R e_R - K_w (w - w_d)) + w x I w.
- The mixer: the least-norm rotor thrusts A^T (A A^T)^-1 (T, M), with the plant's priority
  policy when the rotors cannot make them: yaw given up first, then roll and pitch, the thrust
  kept, then each rotor clipped (Rust: `plant::rotors::Rotors::allocate`).

Pure Python (no numpy), so a controller on the bare package can use it. The test suite checks it
against the Rust loops to round-off.
"""

import math

from . import wire

SATURATION_NONE, SATURATION_YAW, SATURATION_ROLL_PITCH, SATURATION_THRUST = "none", "yaw", "roll_pitch", "thrust"


def _preset(layout, arm_m):
    first = {"x": 45.0, "plus": 0.0}[layout]
    pos = []
    for i in range(4):
        a = math.radians(first - 90.0 * i)
        pos.append((arm_m * math.cos(a), arm_m * math.sin(a), 0.0))
    return pos, [1.0, -1.0, 1.0, -1.0]


def _inverse(m):
    """Gauss-Jordan with partial pivoting of a small square matrix (lists of rows)."""
    n = len(m)
    a = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(m)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(a[r][c]))
        if abs(a[p][c]) < 1e-300:
            raise ValueError("the rotors cannot produce every wrench (the allocation is singular)")
        a[c], a[p] = a[p], a[c]
        pivot = a[c][c]
        a[c] = [v / pivot for v in a[c]]
        for r in range(n):
            if r != c and a[r][c] != 0.0:
                f = a[r][c]
                a[r] = [v - f * w for v, w in zip(a[r], a[c])]
    return [row[n:] for row in a]


class Rotors:
    """The mixer's model of the rotors (the keys of `[plant.rotors]`, Hummingbird defaults)."""

    def __init__(self, layout="x", arm_length_m=0.17, positions_m=None, directions=None,
                 k_eta_n_per_rad2_s2=5.57e-6, k_m_nm_per_rad2_s2=1.36e-7, speed_min_rad_s=0.0,
                 speed_max_rad_s=1500.0):
        if positions_m:
            self.positions, self.directions = [tuple(p) for p in positions_m], list(directions)
        else:
            self.positions, self.directions = _preset(layout, arm_length_m)
        self.k_eta, self.k_m = k_eta_n_per_rad2_s2, k_m_nm_per_rad2_s2
        self.speed_min, self.speed_max = speed_min_rad_s, speed_max_rad_s
        n = len(self.positions)
        ratio = self.k_m / self.k_eta
        a = [[1.0] * n, [p[1] for p in self.positions], [-p[0] for p in self.positions],
             [ratio * d for d in self.directions]]
        gram = [[sum(a[i][k] * a[j][k] for k in range(n)) for j in range(4)] for i in range(4)]
        g = _inverse(gram)
        # wrench_to_thrust[i][j]: rotor i's thrust per unit of wrench component j.
        self.w2t = [[sum(a[k][i] * g[k][j] for k in range(4)) for j in range(4)] for i in range(n)]

    def limit(self, w):
        return min(max(w, self.speed_min), self.speed_max)

    def wrench(self, speeds):
        out = [0.0, 0.0, 0.0, 0.0]
        for (x, y, _), d, w in zip(self.positions, self.directions, speeds):
            t = self.k_eta * w * w
            out[0] += t
            out[1] += y * t
            out[2] -= x * t
            out[3] += d * self.k_m * w * w
        return out

    def _thrusts(self, wrench):
        return [sum(row[j] * wrench[j] for j in range(4)) for row in self.w2t]

    def allocate(self, wrench):
        """(speeds rad/s, achieved wrench, saturation) for (T, Mx, My, Mz)."""
        lo, hi = self.k_eta * self.speed_min ** 2, self.k_eta * self.speed_max ** 2
        t, mx, my, mz = wrench
        base = self._thrusts([t, 0.0, 0.0, 0.0])
        rp = self._thrusts([0.0, mx, my, 0.0])
        yaw = self._thrusts([0.0, 0.0, 0.0, mz])
        with_rp = [b + r for b, r in zip(base, rp)]
        s = _largest_fit(with_rp, yaw, lo, hi)
        if s is not None:
            f = [b + y * s for b, y in zip(with_rp, yaw)]
            saturation = SATURATION_YAW if s < 1.0 else SATURATION_NONE
        else:
            s = _largest_fit(base, rp, lo, hi)
            if s is not None:
                f, saturation = [b + r * s for b, r in zip(base, rp)], SATURATION_ROLL_PITCH
            else:
                f, saturation = base, SATURATION_THRUST
        speeds = [self.limit(math.sqrt(max(fi, 0.0) / self.k_eta)) for fi in f]
        return speeds, self.wrench(speeds), saturation


def _largest_fit(base, step, lo, hi):
    slack = 1e-12
    s = 1.0
    for b, d in zip(base, step):
        if b < lo - slack or b > hi + slack:
            return None
        if d > 0.0:
            s = min(s, (hi - b) / d)
        elif d < 0.0:
            s = min(s, (lo - b) / d)
    return max(s, 0.0)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def rotation(euler_rad):
    """R(phi, theta, psi) = Rz(psi) Ry(theta) Rx(phi), body to world (the plant's), rows."""
    (sf, cf), (st, ct), (sp, cp) = [(math.sin(a), math.cos(a)) for a in euler_rad]
    return [
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ]


class InnerLoop:
    """Rate and attitude loops with their mixer (`[controller.inner]`'s keys, Hummingbird defaults)."""

    def __init__(self, inertia_kg_m2=(3.65e-3, 3.68e-3, 7.03e-3), attitude_gain_per_s2=(544.0,) * 3,
                 rate_gain_per_s=(46.64,) * 3, rotors=None):
        self.inertia = tuple(inertia_kg_m2)
        self.k_r, self.k_w = tuple(attitude_gain_per_s2), tuple(rate_gain_per_s)
        self.rotors = rotors if rotors is not None else Rotors()

    def _gyro(self, w):
        return _cross(w, [i * v for i, v in zip(self.inertia, w)])

    def rates(self, thrust_n, rates_rad_s, omega):
        g = self._gyro(omega)
        m = [self.inertia[i] * (self.k_w[i] * (rates_rad_s[i] - omega[i])) + g[i] for i in range(3)]
        return self.rotors.allocate([thrust_n, *m])

    def attitude(self, thrust_n, r_des, r, omega, rates_ff=(0.0, 0.0, 0.0)):
        rt = lambda a, b: [[sum(a[k][i] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        x, y = rt(r_des, r), rt(r, r_des)
        e = [[0.5 * (x[i][j] - y[i][j]) for j in range(3)] for i in range(3)]
        e_r = (e[2][1], e[0][2], e[1][0])
        e_w = [omega[i] - rates_ff[i] for i in range(3)]
        g = self._gyro(omega)
        m = [self.inertia[i] * (-self.k_r[i] * e_r[i] - self.k_w[i] * e_w[i]) + g[i] for i in range(3)]
        return self.rotors.allocate([thrust_n, *m])

    @staticmethod
    def command(tick, status, asked, allocation):
        """The command sample: rotor speeds, with the wrench they make for the recordings."""
        speeds, achieved, _ = allocation
        cmd = list(speeds) + [0.0] * (wire.MAX_ROTORS - len(speeds))
        return wire.CommandSample(
            tick=tick, status=status, level=wire.LEVEL_ROTOR_SPEEDS,
            thrust_n=achieved[0], torque_nm=tuple(achieved[1:]),
            raw_thrust_n=asked[0], raw_torque_nm=tuple(asked[1:]), rotor_cmd=tuple(cmd),
        )
