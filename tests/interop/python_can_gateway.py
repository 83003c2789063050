"""Join a tbm virtual bus through `tbm bus gateway` with python-can's socketcand interface.

Run by tests/tests/gateway_python_can.rs: sends an SDO upload request for 0x1000 to node 1 and
expects the Rust peer's answer; prints "interop ok" on success.
"""
import sys

import can

host, port, channel = sys.argv[1], int(sys.argv[2]), sys.argv[3]
bus = can.Bus(interface="socketcand", host=host, port=port, channel=channel)
try:
    bus.send(can.Message(arbitration_id=0x601, data=[0x40, 0x00, 0x10, 0, 0, 0, 0, 0], is_extended_id=False))
    for _ in range(50):
        msg = bus.recv(timeout=0.2)
        if msg is None:
            continue
        if msg.arbitration_id == 0x581 and bytes(msg.data) == bytes([0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]):
            print("interop ok")
            sys.exit(0)
        print(f"unexpected {msg}", file=sys.stderr)
    print("no answer from the bus", file=sys.stderr)
    sys.exit(1)
finally:
    bus.shutdown()
