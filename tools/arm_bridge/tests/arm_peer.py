"""A stand-in for the H1-2's DDS side, on CycloneDDS (PyPI `cyclonedds`), for bdg-arm-bridge's
tests: publishes unitree_hg LowState_ on rt/lowstate and reports every LowCmd_ it receives on
rt/arm_sdk and rt/lowcmd, checking each one's CRC with its own implementation.

Loopback only: the testkit sets CYCLONEDDS_URI to the 127.0.0.1 interface, no multicast, and
127.0.0.1 as the only discovery peer.

Output lines (stdout):
  READY
  CMD <topic> <crc ok 0|1> <weight slot27.q> <mode_machine> <enabled motors,> <q 13..26,>
      <kp 13..26,> <kd 13..26,>          (one line)
  DONE <verb>
Commands (stdin): stop | start | badcrc | goodcrc | q <motor> <rad> | quit
"""

import argparse
import struct
import sys
import threading
import time
from dataclasses import dataclass

import cyclonedds.idl.annotations as annotate
import cyclonedds.idl.types as types
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

SLOTS = 35
ARM_MOTORS = list(range(13, 27))


@dataclass
@annotate.final
class MotorCmd_(IdlStruct, typename="unitree_hg.msg.dds_.MotorCmd_"):
    mode: types.uint8
    q: types.float32
    dq: types.float32
    tau: types.float32
    kp: types.float32
    kd: types.float32
    reserve: types.uint32


@dataclass
@annotate.final
class LowCmd_(IdlStruct, typename="unitree_hg.msg.dds_.LowCmd_"):
    mode_pr: types.uint8
    mode_machine: types.uint8
    motor_cmd: types.array[MotorCmd_, SLOTS]
    reserve: types.array[types.uint32, 4]
    crc: types.uint32


@dataclass
@annotate.final
class IMUState_(IdlStruct, typename="unitree_hg.msg.dds_.IMUState_"):
    quaternion: types.array[types.float32, 4]
    gyroscope: types.array[types.float32, 3]
    accelerometer: types.array[types.float32, 3]
    rpy: types.array[types.float32, 3]
    temperature: types.int16


@dataclass
@annotate.final
class MotorState_(IdlStruct, typename="unitree_hg.msg.dds_.MotorState_"):
    mode: types.uint8
    q: types.float32
    dq: types.float32
    ddq: types.float32
    tau_est: types.float32
    temperature: types.array[types.int16, 2]
    vol: types.float32
    sensor: types.array[types.uint32, 2]
    motorstate: types.uint32
    reserve: types.array[types.uint32, 4]


@dataclass
@annotate.final
class LowState_(IdlStruct, typename="unitree_hg.msg.dds_.LowState_"):
    version: types.array[types.uint32, 2]
    mode_pr: types.uint8
    mode_machine: types.uint8
    tick: types.uint32
    imu_state: IMUState_
    motor_state: types.array[MotorState_, SLOTS]
    wireless_remote: types.array[types.uint8, 40]
    reserve: types.array[types.uint32, 4]
    crc: types.uint32


# The structs as C lays them out in memory (the SDK's packing formats): 1004 and 2092 bytes.
LOW_CMD_C = "<2B2x" + "B3x5fI" * SLOTS + "5I"
LOW_STATE_C = "<2I2B2xI" + "13fh2x" + "B3x4f2hf7I" * SLOTS + "40B5I"


def _table():
    table = []
    for byte in range(256):
        crc = byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else (crc << 1)
            crc &= 0xFFFFFFFF
        table.append(crc)
    return table


TABLE = _table()


def crc_of_c_image(image: bytes) -> int:
    """CRC-32/MPEG-2 (table-driven, byte by byte) over each little-endian word's bytes taken
    most significant first, the last word (the crc field) left out."""
    crc = 0xFFFFFFFF
    body = image[:-4]
    for i in range(0, len(body), 4):
        for byte in (body[i + 3], body[i + 2], body[i + 1], body[i]):
            crc = ((crc << 8) & 0xFFFFFFFF) ^ TABLE[(crc >> 24) ^ byte]
    return crc


def pack_low_cmd(cmd: LowCmd_) -> bytes:
    values = [cmd.mode_pr, cmd.mode_machine]
    for m in cmd.motor_cmd:
        values += [m.mode, m.q, m.dq, m.tau, m.kp, m.kd, m.reserve]
    values += list(cmd.reserve) + [cmd.crc]
    return struct.pack(LOW_CMD_C, *values)


def pack_low_state(s: LowState_) -> bytes:
    imu = s.imu_state
    values = list(s.version) + [s.mode_pr, s.mode_machine, s.tick]
    values += list(imu.quaternion) + list(imu.gyroscope) + list(imu.accelerometer)
    values += list(imu.rpy) + [imu.temperature]
    for m in s.motor_state:
        values += [m.mode, m.q, m.dq, m.ddq, m.tau_est] + list(m.temperature) + [m.vol]
        values += list(m.sensor) + [m.motorstate] + list(m.reserve)
    values += list(s.wireless_remote) + list(s.reserve) + [s.crc]
    return struct.pack(LOW_STATE_C, *values)


OUT = threading.Lock()


def say(line: str) -> None:
    with OUT:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class Robot:
    def __init__(self, mode_machine: int):
        self.lock = threading.Lock()
        self.publishing = True
        self.bad_crc = False
        self.q = {m: f32(0.05 * (m - 20)) for m in range(SLOTS)}
        self.mode_machine = mode_machine
        self.tick = 0

    def state(self) -> LowState_:
        with self.lock:
            q = dict(self.q)
            bad = self.bad_crc
        self.tick += 1
        motors = [
            MotorState_(
                mode=1, q=q[m], dq=f32(-0.01 * m), ddq=0.0, tau_est=f32(0.1 * m),
                temperature=[30, 31], vol=f32(48.5), sensor=[0, 0], motorstate=0,
                reserve=[0, 0, 0, 0])
            for m in range(SLOTS)
        ]
        state = LowState_(
            version=[1, 2], mode_pr=0, mode_machine=self.mode_machine, tick=self.tick,
            imu_state=IMUState_(quaternion=[1.0, 0.0, 0.0, 0.0], gyroscope=[0.0] * 3,
                                accelerometer=[0.0, 0.0, 9.81], rpy=[0.0] * 3, temperature=40),
            motor_state=motors, wireless_remote=[0] * 40, reserve=[0] * 4, crc=0)
        state.crc = crc_of_c_image(pack_low_state(state)) ^ (1 if bad else 0)
        return state


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--domain", type=int, required=True)
    parser.add_argument("--rate-hz", type=float, default=200.0)
    parser.add_argument("--mode-machine", type=int, default=6)
    args = parser.parse_args()

    participant = DomainParticipant(args.domain)
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
    writer_qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), xcdr1)
    reader_qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(64), xcdr1)
    state_writer = DataWriter(participant, Topic(participant, "rt/lowstate", LowState_),
                              qos=writer_qos)
    readers = {
        name: DataReader(participant, Topic(participant, name, LowCmd_), qos=reader_qos)
        for name in ("rt/arm_sdk", "rt/lowcmd")
    }
    robot = Robot(args.mode_machine)
    done = threading.Event()

    def publish():
        period = 1.0 / args.rate_hz
        deadline = time.monotonic()
        while not done.is_set():
            with robot.lock:
                on = robot.publishing
            if on:
                state_writer.write(robot.state())
            deadline += period
            pause = deadline - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            else:
                deadline = time.monotonic()

    def report():
        while not done.is_set():
            got = False
            for name, reader in readers.items():
                for cmd in reader.take(N=64):
                    got = True
                    if not isinstance(cmd, LowCmd_):
                        continue  # a writer that went away (CycloneDDS's InvalidSample)
                    ok = crc_of_c_image(pack_low_cmd(cmd)) == cmd.crc
                    enabled = [i for i, m in enumerate(cmd.motor_cmd) if m.mode != 0]
                    arm = [cmd.motor_cmd[i] for i in ARM_MOTORS]
                    say("CMD %s %d %r %d %s %s %s %s" % (
                        name, int(ok), cmd.motor_cmd[27].q, cmd.mode_machine,
                        ",".join(map(str, enabled)) or "-",
                        ",".join(repr(m.q) for m in arm),
                        ",".join(repr(m.kp) for m in arm),
                        ",".join(repr(m.kd) for m in arm)))
            if not got:
                time.sleep(0.002)

    threads = [threading.Thread(target=publish, daemon=True),
               threading.Thread(target=report, daemon=True)]
    for t in threads:
        t.start()
    say("READY")
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        verb = words[0]
        with robot.lock:
            if verb == "stop":
                robot.publishing = False
            elif verb == "start":
                robot.publishing = True
            elif verb == "badcrc":
                robot.bad_crc = True
            elif verb == "goodcrc":
                robot.bad_crc = False
            elif verb == "q":
                robot.q[int(words[1])] = f32(float(words[2]))
            elif verb == "quit":
                break
        say("DONE " + verb)
    done.set()


if __name__ == "__main__":
    main()
