"""Checks the simulator's rigid-body dynamics (`tita sim dynamics`, `tita sim motion`) against
pinocchio, an independent rigid-body engine, both reading the same URDF.

usage: dynamics_pinocchio.py TITA URDF WORKDIR    prints one JSON object: the measured figures

Coordinates. The simulator's base velocity is the torso origin's velocity and its angular
velocity, both in the world frame; pinocchio's free flyer has the same two in the torso frame.
With R the torso's rotation, nu_sim = T nu_pin, T = [[R, 0], [0, R]] (identity on the joints),
so M_pin = T' M_sim T and qdd_sim = T qdd_pin + dT/dt nu_pin. (BASE_POINT below is the point
whose velocity the simulator's base velocity is, in the torso frame: its origin.)

The simulator's step obeys M qdd + b + D (nu + dt qdd) = tau (implicit joint damping D), so
pinocchio's prediction is qdd = (M + dt D)^-1 (tau - rnea(q, v, 0) - D v).
"""
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

TITA, URDF, WORK = sys.argv[1], sys.argv[2], Path(sys.argv[3])
G = np.array([0.0, 0.0, -9.81])
RNG = np.random.default_rng(20261224)

ROOT = ET.parse(URDF).getroot()
JOINT_TYPES = {j.get("name"): j.get("type") for j in ROOT.findall("joint")}
LIMITS = {}
for j in ROOT.findall("joint"):
    if j.get("type") in ("revolute", "prismatic"):
        lim = j.find("limit")
        LIMITS[j.get("name")] = (float(lim.get("lower")), float(lim.get("upper")))
    elif j.get("type") == "continuous":
        LIMITS[j.get("name")] = (-np.pi, np.pi)
BASE_POINT = np.zeros(3)

FREE = pin.buildModelFromUrdf(URDF, pin.JointModelFreeFlyer())
FREE_DATA = FREE.createData()
FIXED = pin.buildModelFromUrdf(URDF)
FIXED_DATA = FIXED.createData()


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def tita(args, config=None):
    cmd = [TITA] + (["--config", str(config)] if config else []) + args
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed: {out.stderr}")
    return json.loads(out.stdout)


def joint_q(model, names, angles, q):
    """Writes joint angles into pinocchio's q (a continuous joint is cos, sin)."""
    for name, theta in zip(names, angles):
        j = model.joints[model.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q], q[j.idx_q + 1] = np.cos(theta), np.sin(theta)
        else:
            q[j.idx_q] = theta


def joint_angles(model, names, q):
    out = []
    for name in names:
        j = model.joints[model.getJointId(name)]
        out.append(np.arctan2(q[j.idx_q + 1], q[j.idx_q]) if j.nq == 2 else q[j.idx_q])
    return np.array(out)


def random_states(count, speed, torque=5.0):
    states = []
    for _ in range(count):
        states.append(
            {
                "base_position_m": RNG.uniform(-1, 1, 3).tolist(),
                "base_rpy_rad": RNG.uniform(-1, 1, 3).tolist(),
                "base_velocity": (RNG.uniform(-1, 1, 6) * speed).tolist(),
                # Away from the limits: a limit reached within the step would act on it (a
                # finger's travel is 35 mm: a fifth of it away).
                "q": {
                    n: float(RNG.uniform(lo + min(0.05, (hi - lo) / 5), hi - min(0.05, (hi - lo) / 5)))
                    for n, (lo, hi) in LIMITS.items()
                },
                "qd": {n: float(RNG.uniform(-1, 1) * speed) for n in LIMITS},
                "tau": {n: float(RNG.uniform(-torque, torque)) for n in LIMITS},
            }
        )
    return states


def compare(state, sim):
    """The simulator's dynamics at one state against pinocchio's."""
    names = sim["joint_names"]
    n = len(names)
    rot = pin.rpy.rpyToMatrix(*state["base_rpy_rad"])
    q = np.zeros(FREE.nq)
    q[:3] = state["base_position_m"]
    q[3:7] = pin.Quaternion(rot).coeffs()
    joint_q(FREE, names, [state["q"][k] for k in names], q)
    # P: pinocchio's velocity order -> the simulator's.
    order = list(range(6)) + [FREE.joints[FREE.getJointId(k)].idx_v for k in names]
    p = np.zeros((6 + n, 6 + n))
    for i, k in enumerate(order):
        p[i, k] = 1.0
    t = np.eye(6 + n)
    t[:3, :3] = rot
    t[:3, 3:6] = -rot @ skew(BASE_POINT)
    t[3:6, 3:6] = rot
    tp = t @ p
    nu_sim = np.array(state["base_velocity"] + [state["qd"][k] for k in names])
    nu_pin = np.linalg.solve(tp, nu_sim)
    w = nu_pin[3:6]
    t_dot = np.zeros((6 + n, 6 + n))
    t_dot[:3, :3] = rot @ skew(w)
    t_dot[:3, 3:6] = -rot @ skew(w) @ skew(BASE_POINT)
    t_dot[3:6, 3:6] = rot @ skew(w)

    m_pin = pin.crba(FREE, FREE_DATA, q)
    m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
    m_sim = tp.T @ np.array(sim["mass_matrix"]) @ tp
    b = pin.rnea(FREE, FREE_DATA, q, nu_pin, np.zeros(FREE.nv))
    d = p.T @ np.diag(sim["damping"]) @ p
    tau = p.T @ np.array([0.0] * 6 + [state["tau"][k] for k in names])
    dt = sim["dt_s"]
    qdd_pin = np.linalg.solve(m_pin + dt * d, tau - b - d @ nu_pin)
    expected = tp @ qdd_pin + t_dot @ p @ nu_pin
    qdd_sim = np.array(sim["qdd"])
    # Backward error: how far the simulator's accelerations are from satisfying pinocchio's
    # equation, relative to the size of its terms.
    qdd_sim_pin = np.linalg.solve(tp, qdd_sim - t_dot @ p @ nu_pin)
    residual = (m_pin + dt * d) @ qdd_sim_pin + b + d @ nu_pin - tau
    scale = np.abs(m_pin).max() * np.abs(qdd_sim_pin).max() + np.abs(b).max() + np.abs(tau).max()
    return {
        "mass_rel": float(np.abs(m_sim - m_pin).max() / np.abs(m_pin).max()),
        "qdd_rel": float(np.abs(qdd_sim - expected).max() / max(1.0, np.abs(expected).max())),
        "backward": float(np.abs(residual).max() / scale),
        "cond": float(np.linalg.cond(m_pin)),
        "com_acc_err": float(np.linalg.norm(np.array(sim["com_acceleration_mps2"]) - G)),
        "mass_kg": sim["mass_kg"],
    }


def check_states(states, dt=None):
    path = WORK / "states.json"
    path.write_text(json.dumps(states))
    args = ["sim", "dynamics", "--state", str(path), "--json"]
    if dt is not None:
        args += ["--dt-s", repr(dt)]
    sims = tita(args)
    return [compare(s, r) for s, r in zip(states, sims)]


def swing(dt):
    """The arm swinging from a moving start on a fixed torso for 0.5 s, every joint held by its
    start's gravity torque (the legs stay put, the arm coasts), against pinocchio's RK4 at
    0.1 ms. No joint damping (a configuration overlay), so energy less work is conserved. The
    gripper's fingers are held at mid-travel (the simulator's `--hold-fingers`; locked joints
    of a reduced model in pinocchio): on a frictionless slide the swinging wrist would throw
    them to their stops."""
    fingers = sorted(n for n, j in JOINT_TYPES.items() if j == "prismatic")
    q0 = {n: 0.0 for n in sorted(LIMITS)}
    q0.update({n: 0.5 * sum(LIMITS[n]) for n in fingers})
    q0.update({"left_leg_2": 0.6, "right_leg_2": 0.6, "left_leg_3": -1.2, "right_leg_3": -1.2})
    q0.update({"joint2": 1.0, "joint3": -1.0, "joint5": 0.5})
    qd0 = {"joint1": 0.3, "joint2": -0.3, "joint3": 0.3, "joint4": 0.5, "joint5": -0.4, "joint6": 0.6}
    full = pin.neutral(FIXED)
    joint_q(FIXED, list(q0), list(q0.values()), full)
    model = pin.buildReducedModel(FIXED, [FIXED.getJointId(n) for n in fingers], full)
    data = model.createData()
    moving = [n for n in sorted(LIMITS) if n not in fingers]
    q = pin.neutral(model)
    joint_q(model, moving, [q0[n] for n in moving], q)
    v = np.zeros(model.nv)
    for k, w in qd0.items():
        v[model.joints[model.getJointId(k)].idx_v] = w
    tau = pin.rnea(model, data, q, np.zeros(model.nv), np.zeros(model.nv))
    tau_by_name = {k: float(tau[model.joints[model.getJointId(k)].idx_v]) for k in moving}
    tau_by_name.update({n: 0.0 for n in fingers})
    state = {"base_position_m": [0.0, 0.0, 1.0], "q": q0, "qd": qd0, "tau": tau_by_name}
    (WORK / "swing.json").write_text(json.dumps(state))
    config = WORK / "no-damping.toml"
    config.write_text("[sim]\njoint_damping_nms = 0.0\nwheel_damping_nms = 0.0\n")
    sim = tita(
        ["sim", "motion", "--state", str(WORK / "swing.json"), "--duration", "0.5",
         "--fixed-base", "--hold-fingers", "--dt-s", repr(dt), "--json"],
        config,
    )
    keep = [i for i, k in enumerate(sim["joint_names"]) if k not in fingers]
    names = [sim["joint_names"][i] for i in keep]
    tau_sim = np.array([tau_by_name[k] for k in names])

    h = 1e-4
    stride = int(round(dt / h))
    assert abs(stride * h - dt) < 1e-12, "the step must be a multiple of 0.1 ms"

    def f(q, v):
        return v, pin.aba(model, data, q, v, tau)

    ref = []
    for k in range(int(round(0.5 / h)) + 1):
        if k % stride == 0:
            ref.append((q.copy(), v.copy()))
        k1 = f(q, v)
        k2 = f(pin.integrate(model, q, k1[0] * h / 2), v + k1[1] * h / 2)
        k3 = f(pin.integrate(model, q, k2[0] * h / 2), v + k2[1] * h / 2)
        k4 = f(pin.integrate(model, q, k3[0] * h), v + k3[1] * h)
        q = pin.integrate(model, q, (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) * h / 6)
        v = v + (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) * h / 6

    def energy(q, v):
        return pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(
            model, data, q
        )

    errors, sim_drift, pin_drift, swing_range, finger_drift = [], [], [], [], []
    angles0 = np.array(sim["samples"][0]["q"])[keep]
    fingers0 = np.delete(np.array(sim["samples"][0]["q"]), keep)
    e_sim0 = sim["samples"][0]["kinetic_j"] + sim["samples"][0]["potential_j"]
    e_pin0 = energy(*ref[0])
    for s, (qp, vp) in zip(sim["samples"], ref):
        angles = np.array(s["q"])[keep]
        finger_drift.append(np.abs(np.delete(np.array(s["q"]), keep) - fingers0).max())
        e = angles - joint_angles(model, names, qp)
        errors.append((e + np.pi) % (2 * np.pi) - np.pi)
        work = float(tau_sim @ (angles - angles0))
        sim_drift.append(s["kinetic_j"] + s["potential_j"] - e_sim0 - work)
        pin_angles = joint_angles(model, names, qp)
        pin_drift.append(energy(qp, vp) - e_pin0 - float(tau_sim @ (pin_angles - angles0)))
        swing_range.append(angles - angles0)
    errors = np.array(errors)
    arm = [i for i, k in enumerate(names) if k.startswith("joint")]
    lo = np.array([LIMITS[k][0] for k in names])
    hi = np.array([LIMITS[k][1] for k in names])
    ref_angles = np.array([joint_angles(model, names, qp) for qp, _ in ref])
    return {
        "dt_s": dt,
        "samples": len(sim["samples"]),
        "rms_rad": float(np.sqrt((errors[:, arm] ** 2).mean())),
        "max_rad": float(np.abs(errors).max()),
        "swing_rad": float(np.abs(np.array(swing_range)).max()),
        "kinetic_max_j": max(s["kinetic_j"] for s in sim["samples"]),
        "energy_drift_j": float(np.abs(sim_drift).max()),
        "pin_energy_drift_j": float(np.abs(pin_drift).max()),
        # The reference stays inside the joint ranges (no limit acts in the simulator either).
        "limit_margin_rad": float(min((ref_angles - lo).min(), (hi - ref_angles).min())),
        # How far the held fingers moved, m.
        "finger_drift_m": float(max(finger_drift)),
    }


def summary(rows, key):
    values = np.array([r[key] for r in rows])
    return {"max": float(values.max()), "median": float(np.median(values))}


still = check_states(random_states(200, 0.0))
moving = random_states(20, 1.0)
steps = [1e-3, 5e-4, 2.5e-4]
convergence = [summary(check_states(moving, dt), "qdd_rel") | {"dt_s": dt} for dt in steps]
# Falling free, no joint torque: every body accelerates at g (at rest exactly; spinning, the
# step's change of momentum is measured at its end, within O(dt)).
falling = check_states(random_states(50, 0.0, torque=0.0))
spinning = [summary(check_states(random_states(20, 1.0, torque=0.0), dt), "com_acc_err") | {"dt_s": dt} for dt in steps]
result = {
    "free_fall": {"at_rest": summary(falling, "com_acc_err"), "spinning": spinning},
    "zero_velocity": {
        "states": len(still),
        "mass_rel": summary(still, "mass_rel"),
        "qdd_rel": summary(still, "qdd_rel"),
        "backward": summary(still, "backward"),
        "cond_max": max(r["cond"] for r in still),
        "com_acc_err_mps2": summary(still, "com_acc_err"),
        "mass_kg": still[0]["mass_kg"],
        "pin_mass_kg": float(sum(i.mass for i in FREE.inertias)),
    },
    "velocity": convergence,
    "swing": [swing(1e-3), swing(5e-4)],
}
print(json.dumps(result))
