"""python-canopen (a CANopen stack we did not write) reads emulated drive A's objects through
`tbm bus gateway`, using the EDS file shipped for it. Run by tests/tests/gateway_python_can.rs;
prints "canopen ok" on success."""
import sys

import canopen

host, port, channel, eds = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
network = canopen.Network()
network.connect(interface="socketcand", host=host, port=port, channel=channel)
try:
    node = network.add_node(1, eds)
    node.sdo.RESPONSE_TIMEOUT = 2.0
    device_type = node.sdo[0x1000].raw          # expedited upload
    name = node.sdo[0x1008].raw                 # segmented upload
    max_torque = node.sdo[0x6072].raw
    assert device_type & 0xFFFF == 402, hex(device_type)
    assert "402" in name, name
    print(f"canopen ok device_type={device_type:#x} name={name!r} max_torque={max_torque}")
finally:
    network.disconnect()
