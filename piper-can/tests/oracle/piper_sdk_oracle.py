"""Encodes and decodes PiPER CAN frames with the vendor's SDK (piper_sdk, C_PiperParserV2),
offline, for the codec's golden test. Reads one JSON object on stdin:

  {"encode": [{"kind": ..., <SDK constructor arguments>}...], "decode": [{"id": N, "data": [8 ints]}...]}

and writes {"encode": [{"id": N, "data": [...]}...], "decode": [{<SDK field>: int}...]}. Any
failure is an exception (non-zero exit)."""

import json
import sys

import can
from piper_sdk import C_PiperParserV2
from piper_sdk.piper_msgs.msg_v2 import ArmMsgType, PiperMessage
from piper_sdk.piper_msgs.msg_v2.transmit import (
    ArmMsgGripperCtrl,
    ArmMsgJointCtrl,
    ArmMsgMotionCtrl_1,
    ArmMsgMotionCtrl_2,
    ArmMsgMotorEnableDisableConfig,
)

parser = C_PiperParserV2()


def encode(case):
    kind = case.pop("kind")
    m = PiperMessage()
    if kind == "motor_enable":
        m.type_ = ArmMsgType.PiperMsgMotorEnableDisableConfig
        m.arm_motor_enable = ArmMsgMotorEnableDisableConfig(**case)
    elif kind == "motion_control_1":
        m.type_ = ArmMsgType.PiperMsgMotionCtrl_1
        m.arm_motion_ctrl_1 = ArmMsgMotionCtrl_1(**case)
    elif kind == "motion_mode":
        m.type_ = ArmMsgType.PiperMsgMotionCtrl_2
        m.arm_motion_ctrl_2 = ArmMsgMotionCtrl_2(**case)
    elif kind in ("joint_12", "joint_34", "joint_56"):
        m.type_ = {
            "joint_12": ArmMsgType.PiperMsgJointCtrl_12,
            "joint_34": ArmMsgType.PiperMsgJointCtrl_34,
            "joint_56": ArmMsgType.PiperMsgJointCtrl_56,
        }[kind]
        m.arm_joint_ctrl = ArmMsgJointCtrl(**case)
    elif kind == "gripper":
        m.type_ = ArmMsgType.PiperMsgGripperCtrl
        m.arm_gripper_ctrl = ArmMsgGripperCtrl(**case)
    else:
        raise ValueError(f"unknown kind {kind}")
    tx = can.Message()
    if not parser.EncodeMessage(m, tx):
        raise RuntimeError(f"EncodeMessage refused {kind}")
    return {"id": int(tx.arbitration_id), "data": [int(b) for b in tx.data]}


def fields(obj, names):
    return {n: int(getattr(obj, n)) for n in names}


def decode(case):
    cid = case["id"]
    rx = can.Message(arbitration_id=cid, data=bytes(case["data"]), is_extended_id=False)
    m = PiperMessage()
    if not parser.DecodeMessage(rx, m):
        raise RuntimeError(f"DecodeMessage refused id 0x{cid:X}")
    if cid == 0x2A1:
        s = m.arm_status_msgs
        out = fields(s, ["ctrl_mode", "arm_status", "mode_feed", "teach_status",
                         "motion_status", "trajectory_num", "err_code"])
        e = s.err_status
        out["angle_limit"] = [bool(getattr(e, f"joint_{j}_angle_limit")) for j in range(1, 7)]
        out["communication"] = [bool(getattr(e, f"communication_status_joint_{j}"))
                                for j in range(1, 7)]
        return out
    if 0x2A2 <= cid <= 0x2A4:
        names = ["X_axis", "Y_axis", "Z_axis", "RX_axis", "RY_axis", "RZ_axis"]
        k = 2 * (cid - 0x2A2)
        return fields(m.arm_end_pose, names[k:k + 2])
    if 0x2A5 <= cid <= 0x2A7:
        k = 2 * (cid - 0x2A5) + 1
        return fields(m.arm_joint_feedback, [f"joint_{k}", f"joint_{k + 1}"])
    if cid == 0x2A8:
        g = m.gripper_feedback
        out = fields(g, ["grippers_angle", "grippers_effort", "status_code"])
        out["bits"] = [n for n in ["voltage_too_low", "motor_overheating", "driver_overcurrent",
                                   "driver_overheating", "sensor_status", "driver_error_status",
                                   "driver_enable_status", "homing_status"]
                       if getattr(g.foc_status, n)]
        return out
    if 0x251 <= cid <= 0x256:
        h = getattr(m, f"arm_high_spd_feedback_{cid - 0x250}")
        return fields(h, ["motor_speed", "current", "pos"])
    if 0x261 <= cid <= 0x266:
        lo = getattr(m, f"arm_low_spd_feedback_{cid - 0x260}")
        out = fields(lo, ["vol", "foc_temp", "motor_temp", "foc_status_code", "bus_current"])
        out["enabled"] = bool(lo.foc_status.driver_enable_status)
        out["collision"] = bool(lo.foc_status.collision_status)
        return out
    if cid == 0x151:
        return fields(m.arm_motion_ctrl_2, ["ctrl_mode", "move_mode", "move_spd_rate_ctrl",
                                            "mit_mode", "residence_time"])
    if 0x155 <= cid <= 0x157:
        k = 2 * (cid - 0x155) + 1
        return fields(m.arm_joint_ctrl, [f"joint_{k}", f"joint_{k + 1}"])
    if cid == 0x159:
        return fields(m.arm_gripper_ctrl, ["grippers_angle", "grippers_effort", "status_code",
                                           "set_zero"])
    raise ValueError(f"no field list for id 0x{cid:X}")


def main():
    req = json.load(sys.stdin)
    json.dump({"encode": [encode(c) for c in req["encode"]],
               "decode": [decode(c) for c in req["decode"]]}, sys.stdout)


if __name__ == "__main__":
    main()
