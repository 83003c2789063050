//! The emulated drives as a master meets them: heartbeat loss of the master and the 0x6007
//! reaction within the consumer time, SDO abort codes, illegal controlwords ignored, quick stop,
//! following error, fault reset. Lock-step: time is counted in SYNC periods.

mod common;

use std::time::Duration;

use common::Bench;
use firmware_bridge::canopen::nmt::NmtState;
use firmware_bridge::canopen::sdo::{AbortCode, SdoError};
use firmware_bridge::cia402::{Goal, PowerState};

fn aborted(code: AbortCode) -> Result<(), SdoError> {
    Err(SdoError::Aborted(code))
}

#[test]
fn master_heartbeat_loss_quick_stops_within_the_consumer_time() {
    let mut b = Bench::new();
    b.enable();
    b.cycles(10);
    // The master's heartbeat stops (its SYNC goes on: the plant's lock-step clock still runs).
    b.drop_master_heartbeat = true;
    assert!(
        b.log.iter().any(|f| f == "M> 77F#05"),
        "a master heartbeat was sent"
    );
    // The last heartbeat went out at the latest in the cycle before; the consumer time is 300 ms.
    let t_last = b.now - b.period;
    let consumer = Duration::from_millis(300);
    let reacted = b
        .until(40, |b| {
            b.state(0) != PowerState::OperationEnabled && b.state(1) != PowerState::OperationEnabled
        })
        .expect("both drives react");
    let t_react = b.now;
    // Within the consumer time (plus the 100 ms heartbeat period the last one may be old and the
    // one SYNC period the check runs in), not before it.
    assert!(
        t_react <= t_last + consumer + b.period,
        "reacted at {t_react:?}, last heartbeat {t_last:?}"
    );
    assert!(t_react >= t_last + consumer - Duration::from_millis(100) - b.period);
    assert!(reacted > 0);
    // 0x6007 = 3: quick stop; EMCY 0x8130 from both drives; 0x1029 = 0: Pre-operational.
    for k in 0..2 {
        assert_eq!(b.state(k), PowerState::QuickStopActive);
    }
    let e: Vec<(u8, u16)> = b
        .emergencies()
        .iter()
        .map(|(_, n, e)| (*n, e.code))
        .collect();
    assert!(
        e.contains(&(1, 0x8130)) && e.contains(&(2, 0x8130)),
        "{e:?}"
    );
    assert_eq!(
        b.machine.drive_a().nmt_state(),
        Some(NmtState::PreOperational)
    );
    // 0x605A = 2: the quick stop ramp ends in Switch on disabled.
    b.until(100, |b| {
        b.state(0) == PowerState::SwitchOnDisabled && b.state(1) == PowerState::SwitchOnDisabled
    })
    .expect("quick stop completes in Switch on disabled");
    assert!(b.machine.outputs().velocity_a_deg_s.abs() < 1.0);
}

#[test]
fn abort_connection_option_fault_and_disable_voltage() {
    for (option, expect) in [(1i16, PowerState::Fault), (2, PowerState::SwitchOnDisabled)] {
        let mut b = Bench::new();
        b.enable();
        for node in [1u8, 2] {
            b.write(node, 0x6007, 0, &option.to_le_bytes()).unwrap();
        }
        b.drop_master_heartbeat = true;
        b.until(40, |b| b.state(0) == expect && b.state(1) == expect)
            .unwrap_or_else(|| panic!("0x6007 = {option}: {:?}", b.state(0)));
        if option == 1 {
            // The error code is the heartbeat's; one EMCY 0x8130 per drive, not two.
            assert_eq!(b.machine.drive_a().app().error_code(), 0x8130);
            let n = b
                .emergencies()
                .iter()
                .filter(|(_, n, e)| *n == 1 && e.code == 0x8130)
                .count();
            assert_eq!(n, 1);
        }
    }
}

#[test]
fn sdo_abort_codes() {
    let mut b = Bench::new();
    assert_eq!(
        b.read(1, 0x2FFF, 0).map(|_| ()),
        aborted(AbortCode::NoObject)
    );
    assert_eq!(
        b.read(1, 0x6040, 7).map(|_| ()),
        aborted(AbortCode::NoSubIndex)
    );
    assert_eq!(b.write(1, 0x6041, 0, &[0, 0]), aborted(AbortCode::ReadOnly));
    assert_eq!(b.write(1, 0x1000, 0, &[0; 4]), aborted(AbortCode::ReadOnly));
    assert_eq!(b.write(1, 0x1A00, 1, &[0; 4]), aborted(AbortCode::ReadOnly));
    assert_eq!(b.write(1, 0x1400, 1, &[0; 4]), aborted(AbortCode::ReadOnly));
    assert_eq!(
        b.read(1, 0x2100, 0).map(|_| ()),
        aborted(AbortCode::WriteOnly)
    );
    assert_eq!(
        b.write(1, 0x6060, 0, &[8, 0]),
        aborted(AbortCode::LengthMismatch)
    );
    assert_eq!(
        b.write(1, 0x6072, 0, &[1]),
        aborted(AbortCode::LengthMismatch)
    );
    assert_eq!(b.write(1, 0x6060, 0, &[3]), aborted(AbortCode::ValueRange));
    assert_eq!(
        b.write(1, 0x6072, 0, &2000u16.to_le_bytes()),
        aborted(AbortCode::ValueRange)
    );
    assert_eq!(
        b.write(1, 0x6007, 0, &7i16.to_le_bytes()),
        aborted(AbortCode::ValueRange)
    );
    // The position preset is refused while the power stage is on.
    b.enable();
    assert_eq!(
        b.write(1, 0x2100, 0, &0i32.to_le_bytes()),
        aborted(AbortCode::DeviceState)
    );
    // The sensor node and the instrument have servers too.
    assert_eq!(
        b.read(3, 0x7130, 9).map(|_| ()),
        aborted(AbortCode::NoSubIndex)
    );
    assert_eq!(
        b.write(10, 0x2000, 1, &[0, 0]),
        aborted(AbortCode::ReadOnly)
    );
    assert_eq!(b.read(10, 0x1000, 0).unwrap(), [0; 4]);
}

#[test]
fn illegal_controlwords_are_ignored() {
    let mut b = Bench::new();
    b.start_up();
    b.send_rpdos = false;
    let sw = |b: &mut Bench| {
        let d = b.read(1, 0x6041, 0).unwrap();
        u16::from_le_bytes([d[0], d[1]])
    };
    assert_eq!(sw(&mut b) & 0x4F, 0x40, "switch on disabled");
    // Enable operation and switch on straight from Switch on disabled: accepted, ignored.
    for cw in [0x000Fu16, 0x0007] {
        b.write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
        b.cycle();
        assert_eq!(b.state(0), PowerState::SwitchOnDisabled, "cw {cw:#06x}");
    }
    // Fault reset held high from Switch on disabled does nothing either.
    b.write(1, 0x6040, 0, &0x0080u16.to_le_bytes()).unwrap();
    assert_eq!(b.state(0), PowerState::SwitchOnDisabled);
    // The legal sequence: shutdown, switch on, enable operation.
    for (cw, state) in [
        (0x0006u16, PowerState::ReadyToSwitchOn),
        (0x0007, PowerState::SwitchedOn),
        (0x000F, PowerState::OperationEnabled),
    ] {
        b.write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
        assert_eq!(b.state(0), state);
    }
    assert_eq!(sw(&mut b) & 0x6F, 0x27);
    // From Operation enabled, shutdown is legal (8), but a fault reset edge is not.
    b.write(1, 0x6040, 0, &0x008Fu16.to_le_bytes()).unwrap();
    assert_eq!(b.state(0), PowerState::OperationEnabled);
}

#[test]
fn following_error_faults_with_emcy_and_fault_reset_recovers() {
    let mut b = Bench::new();
    b.enable();
    let p = b.signal("drive_a_position_deg").unwrap();
    // A 20 deg step in CSP: the position loop cannot follow within 5 deg in 100 ms.
    b.target_deg = [Some(p + 20.0), None];
    b.until(30, |b| b.state(0) == PowerState::Fault)
        .expect("following error fault");
    let e = b.emergencies();
    assert!(
        e.iter().any(|(_, n, e)| *n == 1 && e.code == 0x8611),
        "{e:?}"
    );
    let d = b.read(1, 0x603F, 0).unwrap();
    assert_eq!(u16::from_le_bytes([d[0], d[1]]), 0x8611);
    // The drive client does not reset by itself; a new goal does (rising edge of bit 7).
    b.target_deg = [None, None];
    let now = b.now;
    b.links[0].client_mut().set_goal(Goal::Disabled, now);
    b.until(20, |b| b.state(0) == PowerState::SwitchOnDisabled)
        .expect("fault reset");
    assert!(
        b.emergencies()
            .iter()
            .any(|(_, n, e)| *n == 1 && e.code == 0)
    );
    assert_eq!(b.machine.drive_a().app().error_code(), 0);
}

#[test]
fn quick_stop_option_6_stays_in_quick_stop_active_and_can_resume() {
    let mut b = Bench::new();
    b.write(1, 0x605A, 0, &6i16.to_le_bytes()).unwrap();
    b.enable();
    b.send_rpdos = false;
    // The RPDO latched last cycle is applied on the next SYNC (and would re-enable): let it pass.
    b.cycle();
    b.write(1, 0x6040, 0, &0x0002u16.to_le_bytes()).unwrap();
    assert_eq!(b.state(0), PowerState::QuickStopActive);
    b.cycles(30);
    assert_eq!(b.state(0), PowerState::QuickStopActive);
    // Transition 16 (5..=8 only): enable operation resumes.
    b.write(1, 0x6040, 0, &0x000Fu16.to_le_bytes()).unwrap();
    assert_eq!(b.state(0), PowerState::OperationEnabled);
}

#[test]
fn cst_limits_the_torque_to_0x6072_and_flags_internal_limit() {
    let mut b = Bench::new();
    b.start_up();
    b.send_rpdos = false;
    b.write(1, 0x6060, 0, &[10]).unwrap();
    b.write(1, 0x6072, 0, &300u16.to_le_bytes()).unwrap();
    // Ask for 60 N m (600 per mille) with 30 N m allowed.
    b.write(1, 0x6071, 0, &600i16.to_le_bytes()).unwrap();
    for cw in [0x0006u16, 0x0007, 0x000F] {
        b.write(1, 0x6040, 0, &cw.to_le_bytes()).unwrap();
    }
    b.cycles(5);
    let t = b.machine.outputs().motor_torque_a_nm;
    assert!((t.abs() - 30.0).abs() < 0.5, "motor torque {t}");
    let d = b.read(1, 0x6041, 0).unwrap();
    let sw = u16::from_le_bytes([d[0], d[1]]);
    assert!(sw & 0x0800 != 0, "internal limit bit in {sw:#06x}");
    assert_eq!(b.read(1, 0x6061, 0).unwrap(), [10]);
}

#[test]
fn nmt_reset_node_reboots_and_forgets_settings() {
    let mut b = Bench::new();
    b.enable();
    b.master.nmt(
        firmware_bridge::canopen::nmt::NmtCommand::ResetNode,
        firmware_bridge::canopen::nmt::NmtTarget::Node(
            firmware_bridge::canopen::NodeId::new(2).unwrap(),
        ),
    );
    b.exchange();
    assert!(b.log.iter().filter(|f| *f == "P> 702#00").count() >= 2);
    assert_eq!(b.state(1), PowerState::SwitchOnDisabled);
    assert_eq!(
        b.machine.drive_b().nmt_state(),
        Some(NmtState::PreOperational)
    );
    // The drive link saw the reboot and runs the start-up again.
    b.until(50, |b| {
        *b.links[1].startup_status() == firmware_bridge::cia402::StartupStatus::Done
    })
    .expect("start-up again");
    let d = b.read(2, 0x6072, 0).unwrap();
    assert_eq!(u16::from_le_bytes([d[0], d[1]]), 800);
}
