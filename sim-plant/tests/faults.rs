//! Every fault injection, observed on the bus by the scripted master. Lock-step.

mod common;

use common::Bench;
use firmware_bridge::cia402::PowerState;
use firmware_bridge::frame::CanFrame;

fn i16_at(f: &CanFrame, byte: usize) -> i16 {
    let p = f.payload();
    i16::from_le_bytes([p[byte], p[byte + 1]])
}

/// Mean of a sensor TPDO1 channel (0..=3) over the frames of cycles `from..to`, in bus units.
fn mean(b: &Bench, channel: usize, from: u64, to: u64) -> f64 {
    let f = b.frames_with_id(0x183, from, to);
    assert!(!f.is_empty(), "no sensor TPDO in {from}..{to}");
    f.iter()
        .map(|f| f64::from(i16_at(f, 2 * channel)))
        .sum::<f64>()
        / f.len() as f64
}

fn running() -> Bench {
    let mut b = Bench::new();
    b.start_up();
    b
}

#[test]
fn silence_a_node() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("silence:node=drive_b,at={},for=20", c + 2));
    b.cycles(30);
    let from_b = |b: &Bench, lo, hi| {
        b.plant_frames
            .iter()
            .filter(|(k, f)| (lo..hi).contains(k) && f.std_id().is_some_and(|id| id & 0x7F == 2))
            .count()
    };
    assert_eq!(from_b(&b, c + 2, c + 21), 0, "drive B is silent");
    assert!(from_b(&b, c + 23, c + 30) > 0, "and talks again");
    assert!(
        !b.frames_with_id(0x181, c + 2, c + 21).is_empty(),
        "drive A goes on"
    );
}

#[test]
fn freeze_a_sensor_value() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("freeze:channel=torque_a,at={},for=20", c + 5));
    b.cycles(40);
    let frozen: Vec<i16> = b
        .frames_with_id(0x183, c + 6, c + 24)
        .iter()
        .map(|f| i16_at(f, 0))
        .collect();
    assert!(frozen.windows(2).all(|w| w[0] == w[1]), "{frozen:?}");
    let live: Vec<i16> = b
        .frames_with_id(0x183, c + 27, c + 40)
        .iter()
        .map(|f| i16_at(f, 0))
        .collect();
    assert!(
        live.windows(2).any(|w| w[0] != w[1]),
        "noise again: {live:?}"
    );
    // The other channels kept their noise while A was frozen.
    let b_gauge: Vec<i16> = b
        .frames_with_id(0x183, c + 6, c + 24)
        .iter()
        .map(|f| i16_at(f, 2))
        .collect();
    assert!(b_gauge.windows(2).any(|w| w[0] != w[1]));
}

#[test]
fn stale_sensor_tpdo() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("stale:node=sensor,tpdo=2,at={},for=10", c + 3));
    b.cycles(20);
    assert!(b.frames_with_id(0x283, c + 3, c + 13).is_empty());
    assert_eq!(
        b.frames_with_id(0x183, c + 3, c + 13).len(),
        10,
        "TPDO1 goes on"
    );
    assert!(!b.frames_with_id(0x283, c + 14, c + 20).is_empty());
}

#[test]
fn gauge_offset_and_drift() {
    let mut b = running();
    let c = b.cycle;
    b.cycles(40);
    let before = mean(&b, 0, c, c + 40);
    b.inject("gauge-offset:axis=a,nm=5");
    b.cycles(40);
    let after = mean(&b, 0, c + 41, c + 80);
    assert!(
        ((after - before) * 0.01 - 5.0).abs() < 0.1,
        "offset {} N m",
        (after - before) * 0.01
    );
    // Drift 2 N m/s for 50 cycles (1 s): +2 N m at the end, +1 N m on average.
    b.inject("gauge-drift:axis=b,nm_per_s=2,for=50");
    let c2 = b.cycle;
    let base_b = mean(&b, 1, c, c + 40);
    b.cycles(50);
    let last = b.frames_with_id(0x183, c2 + 45, c2 + 50);
    let end = last.iter().map(|f| f64::from(i16_at(f, 2))).sum::<f64>() / last.len() as f64;
    assert!(
        ((end - base_b) * 0.01 - 1.9).abs() < 0.3,
        "drift {}",
        (end - base_b) * 0.01
    );
    b.cycles(10);
    let back = mean(&b, 1, c2 + 52, c2 + 60);
    assert!(((back - base_b) * 0.01).abs() < 0.1, "re-tared");
}

#[test]
fn torque_spike() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("torque-spike:axis=a,nm=100,at={},for=3", c + 2));
    b.cycles(10);
    // Drive A's torque actual (0x6077 in TPDO1, 0.1 N m) shows the spike past the 80 N m limit.
    let torques: Vec<i16> = b
        .frames_with_id(0x181, c, c + 10)
        .iter()
        .map(|f| i16_at(f, 6))
        .collect();
    assert!(torques.contains(&1000), "{torques:?}");
    assert!(torques.last().is_some_and(|t| *t == 0), "{torques:?}");
    // The strain gauge sees it as well.
    let gauge: i16 = b
        .frames_with_id(0x183, c, c + 10)
        .iter()
        .map(|f| i16_at(f, 0).abs())
        .max()
        .unwrap_or(0);
    assert!(gauge > 3000, "gauge peak {gauge}");
}

#[test]
fn drive_fault() {
    let mut b = Bench::new();
    b.enable();
    b.inject("drive-fault:node=drive_b,code=0x7121");
    b.cycles(3);
    let e = b.emergencies();
    assert!(
        e.iter().any(|(_, n, e)| *n == 2 && e.code == 0x7121),
        "{e:?}"
    );
    b.until(50, |b| b.state(1) == PowerState::Fault)
        .expect("drive B in fault");
    assert_eq!(b.state(0), PowerState::OperationEnabled);
    // The master sees it in the statusword.
    let sw = b.signal("drive_b_statusword").unwrap() as u16;
    assert_eq!(sw & 0x4F, 0x08, "{sw:#06x}");
}

#[test]
fn reboot_a_drive() {
    let mut b = Bench::new();
    b.enable();
    let c = b.cycle;
    b.inject(&format!("reboot:node=drive_a,at={}", c + 2));
    b.cycles(5);
    let boot_up = b.frames_with_id(0x701, c + 1, c + 5);
    assert!(
        boot_up.iter().any(|f| f.payload() == [0x00]),
        "drive A sends its boot-up: {boot_up:?}"
    );
    assert_eq!(b.state(1), PowerState::OperationEnabled, "drive B goes on");
    assert_ne!(b.state(0), PowerState::OperationEnabled, "drive A lost it");
    // Pre-operational: no TPDO any more, SDO still served.
    assert!(b.frames_with_id(0x181, c + 3, c + 5).is_empty());
    assert!(b.read(1, 0x1000, 0).is_ok());
}

#[test]
fn garbage_and_unknown_frames() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("garbage:count=30,at={}", c + 1));
    b.inject(&format!("unknown:count=10,at={}", c + 2));
    b.cycles(4);
    let count = |b: &Bench, k| b.plant_frames.iter().filter(|(cy, _)| *cy == k).count();
    assert!(count(&b, c + 1) >= 30 + 3, "garbage burst");
    let unknown: Vec<_> = b
        .plant_frames
        .iter()
        .filter(|(cy, _)| *cy == c + 2)
        .map(|(_, f)| *f)
        .collect();
    assert!(unknown.iter().any(|f| f.is_extended()));
    assert!(unknown.iter().any(|f| f.std_id() == Some(0x7E5)));
    assert!(
        unknown
            .iter()
            .any(|f| f.kind() == firmware_bridge::frame::FrameKind::Remote)
    );
}

#[test]
fn delayed_pdos() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("delay-pdo:node=drive_a,delay=3,at={}", c + 2));
    b.cycles(12);
    // The SYNC of cycle c+2 starts the delay: its TPDOs come out 3 SYNCs later.
    assert!(
        b.frames_with_id(0x181, c + 2, c + 5).is_empty(),
        "a gap of 3 cycles"
    );
    assert_eq!(
        b.frames_with_id(0x181, c + 5, c + 13).len(),
        8,
        "then every cycle again"
    );
    assert_eq!(
        b.frames_with_id(0x182, c + 2, c + 5).len(),
        3,
        "drive B on time"
    );
}

#[test]
fn babbling_node_floods_the_bus() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!(
        "babble:cob_id=0x001,per_cycle=200,at={},for=5",
        c + 1
    ));
    b.cycles(10);
    assert_eq!(b.frames_with_id(0x001, c, c + 10).len(), 5 * 200);
}

/// The `lag` fault is the runner's to apply (the machine has no wall clock): the machine names
/// the lag while the fault lasts and none after.
#[test]
fn lag_is_named_while_it_lasts() {
    let mut b = running();
    let c = b.cycle;
    b.inject(&format!("lag:ms=150,at={},for=3", c + 1));
    assert_eq!(b.machine.answer_lag(), std::time::Duration::ZERO);
    b.cycles(1);
    assert_eq!(b.machine.answer_lag().as_millis(), 150);
    b.cycles(5);
    assert_eq!(b.machine.answer_lag(), std::time::Duration::ZERO);
}

#[test]
fn estop_pressed() {
    let mut b = running();
    b.cycles(2);
    assert_eq!(b.signal("estop"), Some(0.0));
    b.inject("estop:for=5");
    b.cycles(2);
    assert_eq!(b.signal("estop"), Some(1.0));
    b.cycles(6);
    assert_eq!(b.signal("estop"), Some(0.0));
}

/// Mean of drive-side sensor channel 0 (M_A, N m) over cycles `from..to`.
fn mean_torque_a_nm(b: &Bench, from: u64, to: u64) -> f64 {
    mean(b, 0, from, to) * 0.01
}

/// The same hold of both drives (CSP at the start position) on a passive and on a spastic
/// subject: with the extensors' stimulation rising (0.02 + 0.2/s, up to 0.5) M_A on the bus
/// climbs by tens of N m, the instrument's L4/5 moment with it; when the fault ends the subject
/// relaxes and M_A falls back.
#[test]
fn spastic_subject_raises_the_torque_on_the_bus() {
    let run = |spastic: bool| {
        let mut b = Bench::new();
        b.enable();
        b.cycles(50); // settle the hold
        let c = b.cycle;
        if spastic {
            b.inject(&format!(
                "spastic:per_s=0.2,max=0.5,muscles=dorsal,at={},for=150",
                c + 1
            ));
        }
        b.cycles(250);
        (b, c)
    };
    let (passive, c) = run(false);
    let (spastic, c2) = run(true);
    assert_eq!(c, c2, "the same protocol");
    let at = |b: &Bench, k: u64| mean_torque_a_nm(b, c + k, c + k + 10);
    let base = at(&passive, 140);
    assert!(base.abs() < 5.0, "the passive subject at rest: {base} N m");
    // The stimulation reaches its ceiling of 0.5 after 2.4 s (cycle 120): M_A rises until
    // then and holds near its peak after.
    let rising: Vec<f64> = [20, 50, 80, 110, 140]
        .iter()
        .map(|&k| at(&spastic, k))
        .collect();
    assert!(
        rising[..4].windows(2).all(|w| w[1] > w[0]),
        "M_A rises with the stimulation: {rising:?}"
    );
    assert!(
        (rising[4] - rising[3]).abs() < 2.0,
        "M_A holds at the ceiling: {rising:?}"
    );
    assert!(
        rising[4] - base > 15.0,
        "spastic {} N m vs passive {base} N m",
        rising[4]
    );
    // The instrument (simulation only) shows the L4/5 moment rising with it (0x2000:4, 0.01 N m).
    let moment = |b: &Bench, k: u64| {
        let f = b.frames_with_id(0x18A, c + k, c + k + 10);
        assert!(!f.is_empty(), "no instrument TPDO");
        f.iter()
            .map(|f| f64::from(i16_at(f, 6)) * 0.01)
            .sum::<f64>()
            / f.len() as f64
    };
    assert!(
        moment(&spastic, 140) - moment(&passive, 140) > 10.0,
        "L4/5 moment {} vs {}",
        moment(&spastic, 140),
        moment(&passive, 140)
    );
    // The fault ended at c + 151: the subject relaxes to the resting stimulation.
    let relaxed = at(&spastic, 235);
    assert!(
        relaxed < rising[4] - 10.0,
        "relaxed {relaxed} N m after {} N m",
        rising[4]
    );
}

#[test]
fn bad_faults_are_refused() {
    let mut b = running();
    assert!(
        b.machine
            .inject(sim_plant::faults::parse_spec("spastic:per_s=1,max=2").unwrap())
            .is_err()
    );
    assert!(
        b.machine
            .inject(sim_plant::faults::parse_spec("spastic:per_s=-1,max=0.5").unwrap())
            .is_err()
    );
    assert!(sim_plant::faults::parse_spec("spastic:per_s=1,max=0.5,muscles=arms").is_err());
    assert!(
        b.machine
            .inject(sim_plant::faults::parse_spec("silence:node=drive_c").unwrap())
            .is_err()
    );
    assert!(
        b.machine
            .inject(sim_plant::faults::parse_spec("drive-fault:node=sensor").unwrap())
            .is_err()
    );
    for bad in [
        "babble:per_cycle=100000",
        "garbage:count=100000",
        "stale:node=sensor,tpdo=3",
    ] {
        let f = sim_plant::faults::parse_spec(bad).unwrap();
        assert!(b.machine.inject(f).is_err(), "{bad}");
    }
    // A duration that would overflow is just "very long".
    b.inject("estop:for=18446744073709551615");
    b.cycles(2);
    assert_eq!(b.signal("estop"), Some(1.0));
}

#[test]
fn sync_pulse_output_is_echoed_in_the_sensor_status() {
    let mut b = running();
    b.master.send_pdo(0x203, &[1.0]).unwrap();
    b.exchange();
    b.cycles(2);
    assert!(b.machine.sensor().app().sync_out());
    let status = b.signal("sensor_status").unwrap() as u8;
    assert_eq!(status & 0x40, 0x40);
}
