"""RotorPy's own multirotor flown open loop through a rotor-speed command sequence.

usage: python tests/rotorpy_open_loop.py CASE.json OUT.json

CASE.json (written by tests/rotorpy.rs): the vehicle (`mass`, `inertia`, `rotor_pos` in RotorPy's
order, `rotor_directions`, `k_eta`, `k_m`, `tau_m`, `speed_min`, `speed_max`), `aero` (null, or
`c_D`, `k_d`, `k_z`, `k_h`, `k_flap`), `initial_speed`, `dt`, `commands` (one list of rotor
speeds per tick), `winds` (the air's velocity, world frame, per tick) and `ground` (RotorPy's
ground contact on or off). OUT.json: after each
tick, the position (m), the rotation matrix body to world (row-major) and the rotor speeds.
RotorPy's integrator at tight tolerances (RK45, rtol = atol = 1e-12), no motor noise.
"""

import json
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from rotorpy.vehicles.multirotor import Multirotor


def main(case_path, out_path):
    with open(case_path) as f:
        case = json.load(f)
    ixx, iyy, izz = case["inertia"]
    params = {
        "mass": case["mass"], "Ixx": ixx, "Iyy": iyy, "Izz": izz, "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
        "num_rotors": len(case["rotor_pos"]),
        "rotor_pos": {f"r{i + 1}": np.array(p) for i, p in enumerate(case["rotor_pos"])},
        "rotor_directions": np.array(case["rotor_directions"]),
        "rI": np.zeros(3),
        "k_eta": case["k_eta"], "k_m": case["k_m"],
        "tau_m": case["tau_m"], "rotor_speed_min": case["speed_min"], "rotor_speed_max": case["speed_max"],
        "motor_noise_std": 0.0,
    }
    aero = case["aero"]
    if aero is not None:
        params.update({
            "c_Dx": aero["c_D"][0], "c_Dy": aero["c_D"][1], "c_Dz": aero["c_D"][2],
            "k_d": aero["k_d"], "k_z": aero["k_z"], "k_h": aero["k_h"], "k_flap": aero["k_flap"],
        })
    n = params["num_rotors"]
    state = {
        "x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
        "wind": np.zeros(3), "rotor_speeds": np.full(n, case["initial_speed"]),
    }
    vehicle = Multirotor(
        params, initial_state=state, control_abstraction="cmd_motor_speeds", aero=aero is not None,
        enable_ground=case["ground"],
        integrator_kwargs={"method": "RK45", "rtol": 1e-12, "atol": 1e-12},
    )
    out = []
    for command, wind in zip(case["commands"], case["winds"]):
        # The wind of this tick, held over it (as RotorPy's simulator sets it before each step).
        state["wind"] = np.array(wind)
        state = vehicle.step(state, {"cmd_motor_speeds": np.array(command)}, case["dt"])
        r = Rotation.from_quat(state["q"]).as_matrix()
        out.append({"pos": list(state["x"]), "rot": list(r.reshape(-1)), "speeds": list(state["rotor_speeds"])})
    with open(out_path, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
