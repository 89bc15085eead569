"""Checks the whole arm's kinematics (`tita kin` with ten coordinates) against pinocchio, both
reading the same URDF.

usage: kinematics_pinocchio.py TITA URDF COUNT    prints one JSON object: the largest errors

The torso's coordinates are pinocchio's composite root joint PX, PY, PZ, RZ, RY, RX: the torso
at (x, y, z), turned by yaw, then pitch, then roll (the URDF's roll-pitch-yaw convention), the
pitch and roll rates zero (they are measured, not planned). At random configurations, with the
arm inside its joint ranges, the tool frame's placement, its frame Jacobian and its classical
acceleration at zero joint acceleration (both LOCAL_WORLD_ALIGNED) against `tita kin`'s ee_m,
ee_rotation, jacobian and jdot_qd.
"""
import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

TITA, URDF, COUNT = sys.argv[1], sys.argv[2], int(sys.argv[3])
ARM = [f"joint{i}" for i in range(1, 7)]
RNG = np.random.default_rng(20261224)

LIMITS = {}
for j in ET.parse(URDF).getroot().findall("joint"):
    if j.get("name") in ARM:
        lim = j.find("limit")
        LIMITS[j.get("name")] = (float(lim.get("lower")), float(lim.get("upper")))

root = pin.JointModelComposite()
for joint in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
              pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
    root.addJoint(joint)
MODEL = pin.buildModelFromUrdf(URDF, root)
DATA = MODEL.createData()
TCP = MODEL.getFrameId("tcp")
ARM_V = [MODEL.joints[MODEL.getJointId(n)].idx_v for n in ARM]
ARM_Q = [MODEL.joints[MODEL.getJointId(n)].idx_q for n in ARM]
# Columns of pinocchio's velocity that are the ten coordinates: x, y, z, yaw, J1..J6.
COLUMNS = [0, 1, 2, 3] + ARM_V


def csv(values):
    return ",".join(repr(float(v)) for v in values)


def one():
    base = np.concatenate([RNG.uniform(-2, 2, 2), RNG.uniform(0.26, 0.39, 1)])
    yaw, pitch, roll = RNG.uniform(-3.1, 3.1), RNG.uniform(-0.3, 0.3), RNG.uniform(-0.3, 0.3)
    arm = [RNG.uniform(*LIMITS[n]) for n in ARM]
    q10 = np.concatenate([base, [yaw], arm])
    qd10 = RNG.uniform(-1.5, 1.5, 10)

    q = pin.neutral(MODEL)
    q[:6] = np.concatenate([base, [yaw, pitch, roll]])
    for i, angle in zip(ARM_Q, arm):
        q[i] = angle
    v = np.zeros(MODEL.nv)
    v[:4] = qd10[:4]
    for i, rate in zip(ARM_V, qd10[4:]):
        v[i] = rate
    pin.forwardKinematics(MODEL, DATA, q, v, np.zeros(MODEL.nv))
    pin.updateFramePlacements(MODEL, DATA)
    pin.computeJointJacobians(MODEL, DATA, q)
    placement = DATA.oMf[TCP]
    jac = pin.getFrameJacobian(MODEL, DATA, TCP, pin.LOCAL_WORLD_ALIGNED)[:, COLUMNS]
    acc = pin.getFrameClassicalAcceleration(MODEL, DATA, TCP, pin.LOCAL_WORLD_ALIGNED).vector

    cmd = [TITA, "kin", "--q", csv(q10), "--qd", csv(qd10), "--tilt", csv([pitch, roll]), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed: {out.stderr}")
    k = json.loads(out.stdout)
    return {
        "position_m": np.abs(np.array(k["ee_m"]) - placement.translation).max(),
        "rotation": np.abs(np.array(k["ee_rotation"]) - placement.rotation).max(),
        "jacobian": np.abs(np.array(k["jacobian"]) - jac).max(),
        "jdot_qd": np.abs(np.array(k["jdot_qd"]) - acc).max(),
        "jacobian_scale": np.abs(jac).max(),
        "jdot_qd_scale": np.abs(acc).max(),
    }


errors = [one() for _ in range(COUNT)]
print(json.dumps({"configurations": COUNT,
                  **{key: max(e[key] for e in errors) for key in errors[0]}}))
