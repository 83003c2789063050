//! A scripted master (firmware-bridge's `Master`, `DriveLink`, `Startup`, `DriveClient`) brings
//! both emulated drives from boot-up to Operation enabled, reads back every start-up object, runs
//! CSP for 1,000 SYNCs along a ramp and ends in Switch on disabled. Lock-step, no sleeps.

mod common;

use common::Bench;
use firmware_bridge::canopen::MasterEvent;
use firmware_bridge::canopen::heartbeat::HeartbeatEvent;
use firmware_bridge::cia402::{Goal, PowerState};

#[test]
fn boot_up_to_operation_enabled_csp_ramp_and_back() {
    let mut b = Bench::new();
    // Boot-up messages of all four nodes came first.
    for id in ["701#00", "702#00", "703#00", "70A#00"] {
        assert!(b.log.contains(&format!("P> {id}")), "boot-up {id} missing");
    }
    assert!(b.events.iter().any(|(_, e)| matches!(
        e,
        MasterEvent::Heartbeat(HeartbeatEvent::BootUp { node }) if node.get() == 1
    )));
    let cycles = b.enable();
    assert!(cycles < 20, "enabling took {cycles} cycles");
    for k in 0..2 {
        assert_eq!(b.state(k), PowerState::OperationEnabled);
    }

    // Every start-up object reads back what the bus map asked for.
    for node in [1u8, 2] {
        let u16_of = |d: Vec<u8>| u16::from_le_bytes([d[0], d[1]]);
        assert_eq!(
            b.read(node, 0x1000, 0).unwrap(),
            0x0002_0192u32.to_le_bytes()
        );
        assert_eq!(u16_of(b.read(node, 0x1017, 0).unwrap()), 100);
        assert_eq!(
            b.read(node, 0x1016, 1).unwrap(),
            (127u32 << 16 | 300).to_le_bytes()
        );
        assert_eq!(u16_of(b.read(node, 0x6007, 0).unwrap()), 3);
        assert_eq!(u16_of(b.read(node, 0x605A, 0).unwrap()), 2);
        assert_eq!(u16_of(b.read(node, 0x6072, 0).unwrap()), 800);
        assert_eq!(b.read(node, 0x6060, 0).unwrap(), [8]);
        assert_eq!(b.read(node, 0x6061, 0).unwrap(), [8]);
        let sw = u16_of(b.read(node, 0x6041, 0).unwrap());
        assert_eq!(sw & 0x6F, 0x27, "statusword {sw:#06x}");
        // The PDO mapping objects are the bus map's.
        assert_eq!(b.read(node, 0x1A00, 0).unwrap(), [3]);
        assert_eq!(
            b.read(node, 0x1A00, 1).unwrap(),
            0x6041_0010u32.to_le_bytes()
        );
        assert_eq!(
            b.read(node, 0x1600, 3).unwrap(),
            0x6040_0010u32.to_le_bytes()
        );
        assert_eq!(
            b.read(node, 0x1800, 1).unwrap(),
            (0x180u32 + u32::from(node)).to_le_bytes()
        );
        // A segmented upload: the device name.
        assert_eq!(
            b.read(node, 0x1008, 0).unwrap(),
            b"tbm-sim CiA 402 servo drive"
        );
    }

    // CSP along a ramp for 1,000 SYNCs: drive A +4 deg, drive B holds.
    let start = [
        b.signal("drive_a_position_deg").unwrap(),
        b.signal("drive_b_position_deg").unwrap(),
    ];
    let mut worst = [0.0f64; 2];
    for k in 1..=1000u32 {
        let target = [start[0] + 4.0 * f64::from(k) / 1000.0, start[1]];
        b.target_deg = [Some(target[0]), Some(target[1])];
        b.cycle();
        if k > 50 {
            for d in 0..2 {
                let pos = b
                    .signal(["drive_a_position_deg", "drive_b_position_deg"][d])
                    .unwrap();
                // The TPDO answers last cycle's target: compare with the target before.
                let prev = [start[0] + 4.0 * f64::from(k - 1) / 1000.0, start[1]];
                worst[d] = worst[d].max((pos - prev[d]).abs());
            }
        }
        assert_eq!(b.state(0), PowerState::OperationEnabled, "cycle {k}");
        assert_eq!(b.state(1), PowerState::OperationEnabled, "cycle {k}");
    }
    eprintln!("enabled in {cycles} cycles; worst tracking error {worst:?} deg");
    assert!(
        worst[0] < 0.5 && worst[1] < 0.5,
        "following error {worst:?} deg"
    );
    let end = b.signal("drive_a_position_deg").unwrap();
    assert!(
        (end - (start[0] + 4.0)).abs() < 0.5,
        "end {end} from {}",
        start[0]
    );
    // Torque stayed within 0x6072 (80 N m) on both drives.
    for name in ["drive_a_torque_nm", "drive_b_torque_nm"] {
        assert!(b.signal(name).unwrap().abs() <= 80.0);
    }

    // Back to Switch on disabled.
    let now = b.now;
    for l in &mut b.links {
        l.client_mut().set_goal(Goal::Disabled, now);
    }
    b.until(50, |b| b.links.iter().all(|l| l.client().is_reached()))
        .expect("both drives reach Switch on disabled");
    for k in 0..2 {
        assert_eq!(b.state(k), PowerState::SwitchOnDisabled);
    }
    assert!(
        b.emergencies().is_empty(),
        "no EMCY expected: {:?}",
        b.emergencies()
    );
}
