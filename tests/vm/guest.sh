#!/bin/sh
# The VM suite inside the guest (started by /init, busybox sh): vcan0 up, candump recording it,
# then every step below; one marker line per step on the serial console (/dev/console), each
# step's output in /out/STEP.log, and TBM-VM-SUITE PASS or FAIL at the end.
console() { echo "$*" >/dev/console; }
FAILED=0
step() { # NAME COMMAND...
  name=$1; shift
  t0=$(date +%s)
  if "$@" >"/out/$name.log" 2>&1; then
    console "TBM-VM-STEP $name PASS ($(( $(date +%s) - t0 )) s)"
  else
    console "TBM-VM-STEP $name FAIL (exit $?, $(( $(date +%s) - t0 )) s)"
    FAILED=1
  fi
}

vcan_up() {
  ip link add dev vcan0 type vcan && ip link set up dev vcan0 && ip link show dev vcan0
}
step vcan vcan_up || true
if ! ip link show dev vcan0 >/dev/null 2>&1; then
  console "TBM-VM-SUITE FAIL (no vcan0)"
  exit 1
fi

export TBM_TEST_CAN_IFACE=vcan0 TBM_REQUIRE_SOCKETCAN=1
# The transport's own tests: round trip, receive timeout, recv_own_msgs, error frames, bus-off
# (one of them takes vcan0 down and up again, so candump starts after them).
step socketcan_transport /t/deps/firmware_bridge bus::socketcan --test-threads=1

# candump (can-utils) records the interface from here on, in the -l format with timestamps, into
# RAM (a write per frame to the shared folder is too slow under emulation) with a large socket
# buffer (-r), so that it keeps every frame while the guest is busy.
candump -L -r 16777216 vcan0 >/tmp/candump.log 2>/out/candump.err &
CANDUMP=$!
sleep 1

# The plant and the controller as an operator would run them.
plant_and_controller() {
  tbm-sim run --bus socketcan:vcan0 --lockstep --idle-ms 20000 >/out/plant.log 2>&1 &
  sim=$!
  for _ in $(seq 1 100); do grep -q "plant on the bus" /out/plant.log && break; sleep 0.2; done
  rc=0
  tbm run /t/protocols/ramp.toml --bus socketcan:vcan0 --lockstep --out /out/trials --subject vm01 || rc=1
  tbm run /t/protocols/cyclic.toml --bus socketcan:vcan0 --lockstep --out /out/trials --subject vm02 \
    --rom-flexion-deg=-25 || rc=1
  kill "$sim"; wait "$sim"
  ls /out/trials/*/samples.csv /out/trials/*/bus.log || rc=1
  return $rc
}
step plant_and_controller plant_and_controller

# The controller's system tests, the same as over virtual:, now over socketcan:vcan0.
export TBM_TEST_BUS=socketcan:vcan0 TBM_TEST_SLOWDOWN=20 TBM_TEST_KEEP=1 TMPDIR=/out/system
mkdir -p /out/system
step protocols_lockstep /t/deps/protocols_lockstep --test-threads=1
step safety_lockstep /t/deps/safety_lockstep --test-threads=1
step command_bounds /t/deps/command_bounds --test-threads=1
# Node ids other than the built-in map's on both sides, and the scan of the nodes against it.
step busmap /t/deps/busmap --test-threads=1
# tbm commission against drives with a store, their limits across a power-off, the refusals.
step commissioning /t/deps/commissioning --test-threads=1
# The hostile second client, now can-utils' cansend on vcan0 (a process per frame): NMT stop-all
# and of one drive, a foreign RPDO and SYNC, a spoofed gauge TPDO, a burst of TPDO copies and a
# full disk. The replay of every TPDO on 10 SYNCs in a row needs 7 frames per SYNC, more than a
# process per frame keeps up with under emulation: it runs over virtual: only.
export TBM_TEST_HOSTILE_CANSEND=vcan0
step hostile_bus /t/deps/hostile_bus --test-threads=1 \
  --skip tpdo_copies_on_consecutive_syncs_trip_as_duplicates

# The interface going down under a run: on vcan1, an interface of its own (candump records vcan0,
# whose logs are compared with the trials'; these trials, under /out/vcan1-system, are not).
bus_down() {
  ip link add dev vcan1 type vcan && ip link set up dev vcan1 || return 1
  TBM_TEST_BUS_DOWN_IFACE=vcan1 TBM_TEST_BUS=socketcan:vcan1 TMPDIR=/out/vcan1-system \
    /t/deps/bus_down --test-threads=1 --nocapture
}
mkdir -p /out/vcan1-system
step bus_down bus_down

if kill -INT "$CANDUMP" 2>/dev/null; then
  wait "$CANDUMP"
  cp /tmp/candump.log /out/candump.log
  console "TBM-VM-STEP candump PASS ($(wc -l </tmp/candump.log) frames recorded)"
else
  console "TBM-VM-STEP candump FAIL (it stopped early: $(cat /out/candump.err))"
  FAILED=1
fi
if [ "$FAILED" = 0 ]; then console "TBM-VM-SUITE PASS"; else console "TBM-VM-SUITE FAIL"; fi
