"""An independent ROS 2 peer on Cyclone DDS for the ROS 2 gateway (`ros-gateway`).

usage: peer.py SPEC.json REPORT.json

SPEC.json: {"domain": int, "namespace": str, "goals": int, "goal_spacing_s": float,
"timeout_s": float}.

1. Waits for the gateway's joint states, then listens 3 s: the rates of joint_states, /tf and
   ee/pose, the joint names, the frames of /tf.
2. Publishes `goals` PoseStamped goals in frame world, `goal_spacing_s` apart, each 2-4 cm from
   the EE pose the gateway published; for each the delay from its publication to the task
   status "active" carrying its stamp.
3. A goal in frame "map": the task status "rejected" carrying its stamp.
4. A last goal, followed to "settled".
Writes REPORT.json; exits 0 when every part was seen, 1 otherwise.
"""

import json
import math
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl.types as t
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    stamp: Time
    frame_id: str


@dataclass
class String(IdlStruct, typename="std_msgs.msg.dds_.String_"):
    data: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs.msg.dds_.Point_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs.msg.dds_.Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs.msg.dds_.PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class Transform(IdlStruct, typename="geometry_msgs.msg.dds_.Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs.msg.dds_.TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs.msg.dds_.TFMessage_"):
    transforms: t.sequence[TransformStamped]


@dataclass
class JointState(IdlStruct, typename="sensor_msgs.msg.dds_.JointState_"):
    header: Header
    name: t.sequence[str]
    position: t.sequence[t.float64]
    velocity: t.sequence[t.float64]
    effort: t.sequence[t.float64]


LOOPBACK_ONLY = """<CycloneDDS><Domain id="any"><General>
<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""


def stamp_now():
    now = time.time()
    sec = int(now)
    return Time(sec=sec, nanosec=int((now - sec) * 1e9))


def main():
    spec = json.load(open(sys.argv[1]))
    report_path = sys.argv[2]
    report = {"ok": False}
    deadline = time.monotonic() + spec["timeout_s"]
    domain = Domain(spec["domain"], LOOPBACK_ONLY)
    dp = DomainParticipant(spec["domain"])
    ns = spec["namespace"]

    def name(rel):
        return f"rt/{ns}/{rel}" if ns else f"rt/{rel}"

    best_effort = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(64))
    reliable = Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
    )
    joints = DataReader(dp, Topic(dp, name("joint_states"), JointState), qos=best_effort)
    tf = DataReader(dp, Topic(dp, "rt/tf", TFMessage), qos=best_effort)
    ee = DataReader(dp, Topic(dp, name("ee/pose"), PoseStamped), qos=best_effort)
    status = DataReader(dp, Topic(dp, name("ee/task_status"), String), qos=reliable)
    goals = DataWriter(dp, Topic(dp, name("ee/target_pose"), PoseStamped), qos=reliable)

    def save():
        with open(report_path, "w") as f:
            json.dump(report, f, indent=1)

    # 1. Discovery, then the rates.
    while time.monotonic() < deadline and not joints.take(N=64):
        time.sleep(0.01)
    if time.monotonic() >= deadline:
        report["error"] = "no joint states"
        save()
        return 1
    time.sleep(0.5)
    for r in (joints, tf, ee, status):
        r.take(N=4096)
    counts = {"joint_states": 0, "tf": 0, "ee_pose": 0}
    names, frames, ee_pose = [], set(), None
    t0 = time.monotonic()
    while time.monotonic() - t0 < 3.0:
        for m in joints.take(N=256):
            counts["joint_states"] += 1
            names = list(m.name)
        for m in tf.take(N=256):
            counts["tf"] += 1
            for tr in m.transforms:
                frames.add((tr.header.frame_id, tr.child_frame_id))
        for m in ee.take(N=256):
            counts["ee_pose"] += 1
            ee_pose = m
        status.take(N=256)
        time.sleep(0.002)
    span = time.monotonic() - t0
    report["rates_hz"] = {k: v / span for k, v in counts.items()}
    report["joint_names"] = names
    report["tf_frames"] = sorted(f"{p}>{c}" for p, c in frames)
    p = ee_pose.pose.position
    home = [p.x, p.y, p.z]
    report["ee_start_m"] = home

    statuses = []

    def read_status():
        for m in status.take(N=256):
            try:
                statuses.append((time.time(), json.loads(m.data)))
            except ValueError:
                pass

    def goal(target, frame="world"):
        s = stamp_now()
        goals.write(
            PoseStamped(
                header=Header(stamp=s, frame_id=frame),
                pose=Pose(
                    position=Point(x=target[0], y=target[1], z=target[2]),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=0.0),
                ),
            )
        )
        return s.sec + s.nanosec * 1e-9, s

    def wait_for(s, state, limit_s):
        end = time.monotonic() + limit_s
        while time.monotonic() < end:
            read_status()
            for at, st in statuses:
                g = st.get("goal_stamp")
                if g and g["sec"] == s.sec and g["nanosec"] == s.nanosec and st["state"] == state:
                    return at, st
            time.sleep(0.0002)
        return None, None

    # 2. Goals to active.
    latencies = []
    for k in range(spec["goals"]):
        a = 2.4 * k
        target = [home[0] + 0.03 * math.cos(a), home[1] + 0.02 * math.sin(a), home[2] + 0.02]
        sent, s = goal(target)
        at, _ = wait_for(s, "active", 2.0)
        if at is not None:
            latencies.append((at - sent) * 1e3)
        time.sleep(spec["goal_spacing_s"])
    report["active_latency_ms"] = latencies
    # 3. An unknown frame.
    _, s = goal(home, frame="map")
    _, st = wait_for(s, "rejected", 2.0)
    report["unknown_frame"] = st
    # 4. A last goal, settled.
    target = [home[0] + 0.05, home[1], home[2] - 0.03]
    _, s = goal(target)
    _, st = wait_for(s, "settled", 15.0)
    report["settled"] = st
    report["ok"] = (
        len(latencies) == spec["goals"] and report["unknown_frame"] is not None and st is not None
    )
    save()
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
