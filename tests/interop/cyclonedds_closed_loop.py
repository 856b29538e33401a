#!/usr/bin/env python3
"""Eclipse Cyclone DDS (raw DDS, no ROS client library) against the Rust brake loop.

Proves that a second, independent DDS vendor can drive the Rust nodes (RustDDS) on the
wire with nothing but the ROS 2 DDS conventions: hand-written IDL mirrors of
brake_msgs/msg/ForceDemand and SupportingForce (type names `brake_msgs::msg::dds_::X_`,
topics `rt/brake/...`), QoS reliable / volatile / keep-last 10, and XCDR1 (PLAIN_CDR,
little endian) data, which is what RustDDS speaks. Checks, in order:
1. the types serialize as XCDR1 and the writer is pinned to XCDR1. The binding would
   pick XCDR1 for these final, keyless types anyway; the policy keeps it so. An
   XCDR2-only writer does not match the RustDDS reader at all (tried), and for this
   message the XCDR2 bytes differ (`force` at offset 20, not 24);
2. the Cyclone writer matches the controller's force_demand reader and the Cyclone
   reader matches the plant's supporting_force writer;
3. supporting_force arrives as XCDR1 (encapsulation CDR_LE) and decodes;
4. with a ForceDemand of 1570.8 N published repeatedly, supporting_force stays within
   1 % of the demand for 100 consecutive samples (30 s limit).
Prints one line per check, "ALL OK" on success, exits 1 on the first failure.

Run inside a loopback-only network namespace with the plant and controller up, from the checkout:
  unshare -n sh -c 'ip link set lo up; B=target/debug;
    $B/brake_plant_sim > /tmp/p.log 2>&1 & P=$!; $B/brake_controller > /tmp/c.log 2>&1 & C=$!;
    . ./.ros2_env/env.sh; timeout 60 python tests/interop/cyclonedds_closed_loop.py; r=$?;
    kill -INT $P $C; wait; exit $r'
"""
import struct
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos, SampleState, ViewState, InstanceState
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import float64, int32, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
# The raw take gives the serialized bytes with their encapsulation header, so check 3 can
# look at the representation that really came over the wire before decoding it.
from cyclonedds._clayer import ddspy_take

from probe import fail, wait_until

DEMAND_N = 1570.8  # 50 bar set pressure on A_valve = pi (10 mm)^2
TOLERANCE = 0.01  # 1 % of the demand
CONSECUTIVE = 100  # samples in a row inside the band
TIMEOUT_S = 30.0
CDR_LE = b"\x00\x01"  # XCDR1 / PLAIN_CDR, little endian (RTPS encapsulation id)


# --- IDL mirrors of the ROS 2 messages (rosidl's DDS names, final extensibility) ---
@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@final
@dataclass
class ForceDemand(IdlStruct, typename="brake_msgs::msg::dds_::ForceDemand_"):
    header: Header
    force: float64


@final
@dataclass
class SupportingForce(IdlStruct, typename="brake_msgs::msg::dds_::SupportingForce_"):
    header: Header
    force: float64


def demand_now():
    t = time.time_ns()
    # frame_id "brake" puts `force` at offset 24 in XCDR1 but 20 in XCDR2 (8- vs 4-byte
    # alignment of float64), so a representation mix-up cannot go unnoticed.
    return ForceDemand(Header(Time(t // 1_000_000_000, t % 1_000_000_000), "brake"), DEMAND_N)


def main():
    deadline = time.monotonic() + TIMEOUT_S
    qos = Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
        Policy.DataRepresentation(use_cdrv0_representation=True),  # XCDR1 only
    )
    dp = DomainParticipant(0)
    demand_topic = Topic(dp, "rt/brake/force_demand", ForceDemand, qos=qos)
    force_topic = Topic(dp, "rt/brake/supporting_force", SupportingForce, qos=qos)
    writer = DataWriter(dp, demand_topic, qos=qos)
    reader = DataReader(dp, force_topic, qos=qos)

    # 1. Representation: XCDR1 bytes, and the writer really uses them.
    sample = demand_now()
    v1, v2 = sample.serialize(use_version_2=False), sample.serialize(use_version_2=True)
    if v1[:2] != CDR_LE or len(v1) != 4 + 32 or v1 == v2:
        fail(f"unexpected XCDR1 encoding of ForceDemand: {v1.hex()}")
    repr_policy = writer.get_qos()[Policy.DataRepresentation]
    if not repr_policy.use_cdrv0_representation or repr_policy.use_xcdrv2_representation:
        fail(f"writer data representation is {repr_policy}, expected XCDR1 only")
    force_bytes = struct.pack("<d", DEMAND_N)
    print(f"xcdr: ForceDemand = {len(v1)} bytes, header {v1[:2].hex()} (CDR_LE), force at offset "
          f"{v1.index(force_bytes) - 4} (XCDR2 would put it at {v2.index(force_bytes) - 4}); "
          f"writer QoS {repr_policy}", flush=True)

    # 2. Discovery and matching with the Rust nodes.
    wait_until(lambda: len(writer.get_matched_subscriptions()) >= 1, deadline - time.monotonic(),
               "the controller's force_demand reader to match")
    wait_until(lambda: len(reader.get_matched_publications()) >= 1, deadline - time.monotonic(),
               "the plant's supporting_force writer to match")
    print(f"match: force_demand -> {len(writer.get_matched_subscriptions())} reader(s), "
          f"supporting_force <- {len(reader.get_matched_publications())} writer(s)", flush=True)

    # 3 + 4. Drive the loop: keep publishing the demand, watch supporting_force.
    mask = SampleState.Any | ViewState.Any | InstanceState.Any
    in_band = received = 0
    first = last = None
    while in_band < CONSECUTIVE:
        if time.monotonic() > deadline:
            fail(f"supporting_force not within {TOLERANCE:.0%} of {DEMAND_N} N for {CONSECUTIVE} "
                 f"consecutive samples within {TIMEOUT_S} s (received {received}, last "
                 f"{last.force if last else None} N, {in_band} in a row)")
        writer.write(demand_now())
        ret = ddspy_take(reader._ref, mask, 256)
        if isinstance(ret, int):
            fail(f"take on supporting_force returned DDS error {ret}")
        for data, info in ret:
            if not info.valid_data:
                continue
            if data[:2] != CDR_LE:
                fail(f"supporting_force arrived with encapsulation {data[:2].hex()}, expected 0001 (CDR_LE)")
            last = SupportingForce.deserialize(data)
            received += 1
            if first is None:
                first = last
                print(f"decode: first supporting_force {last.force:.2f} N, stamp "
                      f"{last.header.stamp.sec}.{last.header.stamp.nanosec:09d} s, frame_id "
                      f"{last.header.frame_id!r}, encapsulation {data[:2].hex()} (CDR_LE)", flush=True)
            in_band = in_band + 1 if abs(last.force - DEMAND_N) <= TOLERANCE * DEMAND_N else 0
            if in_band >= CONSECUTIVE:
                break
        time.sleep(0.005)

    elapsed = TIMEOUT_S - (deadline - time.monotonic())
    print(f"loop: F_S = {last.force:.2f} N for demand {DEMAND_N} N, {CONSECUTIVE} consecutive samples "
          f"within {TOLERANCE:.0%} after {received} received, {elapsed:.1f} s", flush=True)
    print("ALL OK", flush=True)


if __name__ == "__main__":
    main()
