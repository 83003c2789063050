"""The machine's sensor node, served by python-canopen's LocalNode (a slave we did not write) from
the sensor's EDS, through `tbm bus gateway` (socketcand).

python-canopen does the NMT slave (start, stop, reset), the SDO server (expedited and segmented)
and the heartbeat producer (0x1017, as the master writes it). This script adds what LocalNode
leaves to the application: on every SYNC in Operational it transmits TPDO 1 and 2 as the EDS maps
them, with the angle sensors reading the drives' positions (mirrored from their TPDO 1) and the
gauges at rest, so that the controller's plausibility checks see a consistent machine.

usage: python_canopen_sensor.py HOST PORT CHANNEL EDS NODE_ID DRIVE_A_COB DRIVE_B_COB DEG_PER_INC
       ANGLE_S_DEG SECONDS
Prints "sensor up" once attached and "sensor done: N TPDO sets" when it ends (after SECONDS).
"""

import struct
import sys
import threading
import time

import canopen


def main():
    host, port, channel, eds = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    node_id = int(sys.argv[5])
    cob_a, cob_b = int(sys.argv[6], 0), int(sys.argv[7], 0)
    deg_per_inc = float(sys.argv[8])
    angle_s_deg = float(sys.argv[9])
    seconds = float(sys.argv[10])

    network = canopen.Network()
    network.connect(interface="socketcand", host=host, port=port, channel=channel)
    node = canopen.LocalNode(node_id, eds)
    network.add_node(node)
    node.tpdo.read(from_od=True)

    lock = threading.Lock()
    angles = {"a": None, "b": None}
    sent = [0]

    def on_drive(can_id, data, timestamp):
        # Drive TPDO 1: statusword (u16), position actual (i32, increments), torque actual (i16).
        if len(data) < 6:
            return
        (pos,) = struct.unpack_from("<i", data, 2)
        with lock:
            angles["a" if can_id == cob_a else "b"] = pos * deg_per_inc

    def put(pdo, index, sub, value):
        for var in pdo.map:
            if var.index == index and var.subindex == sub:
                var.raw = value
                return
        raise KeyError(f"0x{index:04X}:{sub} is not mapped in {pdo.name}")

    def on_sync(can_id, data, timestamp):
        if node.nmt.state != "OPERATIONAL":
            return
        with lock:
            a, b = angles["a"], angles["b"]
        if a is None or b is None:
            return
        t1, t2 = node.tpdo[1], node.tpdo[2]
        # CiA 404 analog inputs, 0.01 units per increment (the bus map's scale).
        put(t1, 0x7130, 1, 0)
        put(t1, 0x7130, 2, 0)
        put(t1, 0x7130, 3, round(a * 100))
        put(t1, 0x7130, 4, round(b * 100))
        put(t2, 0x7130, 5, round(angle_s_deg * 100))
        put(t2, 0x6020, 1, 0)
        put(t2, 0x2100, 0, 0)
        t1.transmit()
        t2.transmit()
        sent[0] += 1

    network.subscribe(cob_a, on_drive)
    network.subscribe(cob_b, on_drive)
    network.subscribe(0x80, on_sync)
    # Power on: python-canopen sends the boot-up in Initialising, then the node waits in
    # Pre-operational (its heartbeat starts once the master writes 0x1017).
    node.nmt.state = "INITIALISING"
    node.nmt.state = "PRE-OPERATIONAL"
    print("sensor up", flush=True)
    time.sleep(seconds)
    network.disconnect()
    print(f"sensor done: {sent[0]} TPDO sets", flush=True)


if __name__ == "__main__":
    main()
