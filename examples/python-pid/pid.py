"""The cascaded PID of examples/pid-controller, in Python, operation for operation.

It flies on what a real controller has (the clock, the reference and the estimator's output),
and gives the same trace digest as the Rust one, bit for bit: both do the same IEEE-754
operations in the same order and call the same libm for sin, cos and atan.
"""

import math

import quadbench


class Pid(quadbench.Controller):
    def __init__(self, p):
        self.pos_omega = p.number("pos_omega_rad_s", 2.0)
        self.pos_zeta = p.number("pos_zeta", 1.0)
        self.pos_ki = p.number("pos_ki", 1.0)
        self.att_omega = p.number("att_omega_rad_s", 12.0)
        self.att_zeta = p.number("att_zeta", 0.9)
        self.max_tilt = p.number("max_tilt_rad", 0.6)
        self.min_tilt_cos = p.number("min_tilt_cos", 0.5)
        self.mass = p.number("model.mass_kg", 1.0)
        self.grav = p.number("model.gravity_mps2", 9.81)
        self.inertia = [float(v) for v in p.get("model.inertia_kg_m2", [0.62, 0.62, 1.24])]
        self.integral = [0.0, 0.0, 0.0]

    def reset(self):
        self.integral = [0.0, 0.0, 0.0]

    def step(self, tick, est):
        r = tick.reference
        dt = tick.period_s
        grav = self.grav
        kp = self.pos_omega * self.pos_omega
        kd = 2.0 * self.pos_zeta * self.pos_omega
        # Position error and its rate, reference minus vehicle.
        err = ((-est.x_err[0], -est.x_err[1]), (-est.y_err[0], -est.y_err[1]), (-est.z_err[0], -est.z_err[1]))
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            self.integral[i] += err[i][0] * dt
            acc[i] = r.acc_mps2[i] + kp * err[i][0] + kd * err[i][1] + self.pos_ki * self.integral[i]
        # Desired tilt for the desired acceleration at the estimated yaw.
        psi = r.yaw_rad + est.yaw_err[0]
        sp = math.sin(psi)
        cp = math.cos(psi)
        gz = acc[2] + grav
        theta_d = clamp(math.atan((acc[0] * cp + acc[1] * sp) / gz), self.max_tilt)
        phi_d = clamp(math.atan((acc[0] * sp - acc[1] * cp) / gz), self.max_tilt)
        # Tilt and its rate from the estimated acceleration and jerk.
        ax = r.acc_mps2[0] + est.x_err[2]
        ay = r.acc_mps2[1] + est.y_err[2]
        jx = r.jerk_mps3[0] + est.x_err[3]
        jy = r.jerk_mps3[1] + est.y_err[3]
        theta = math.atan((ax * cp + ay * sp) / grav)
        phi = math.atan((ax * sp - ay * cp) / grav)
        q = (jx * cp + jy * sp) / grav
        p = (jx * sp - jy * cp) / grav
        tilt_cos = math.cos(phi) * math.cos(theta)
        thrust = self.mass * gz / (tilt_cos if tilt_cos > self.min_tilt_cos else self.min_tilt_cos)
        ka = self.att_omega * self.att_omega
        kr = 2.0 * self.att_zeta * self.att_omega
        torque = (
            self.inertia[0] * (ka * (phi_d - phi) - kr * p),
            self.inertia[1] * (ka * (theta_d - theta) - kr * q),
            self.inertia[2] * (-ka * est.yaw_err[0] - kr * est.yaw_err[1]),
        )
        return quadbench.CommandSample(
            tick=tick.tick,
            status=est.status & quadbench.status.INPUT_FLAGS,
            thrust_n=thrust if thrust > 0.0 else 0.0,
            torque_nm=torque,
            raw_thrust_n=thrust,
            raw_torque_nm=torque,
        )


def clamp(v, limit):
    """Rust's `f64::clamp(-limit, limit)`."""
    return -limit if v < -limit else (limit if v > limit else v)


if __name__ == "__main__":
    quadbench.serve(Pid)
