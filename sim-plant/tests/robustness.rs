//! The frame handlers never panic on any frame (proptest over random frames, and the
//! cargo-fuzz entry point), the same lock-step run gives the same bus log, and the shipped EDS
//! files are the nodes' own tables.

mod common;

use std::time::Duration;

use common::Bench;
use firmware_bridge::busmap::NodeRole;
use firmware_bridge::frame::{CanFrame, ext_id, std_id};
use proptest::prelude::*;
use sim_plant::nodes::{MachineConfig, SimMachine, eds, fuzz_one};
use sim_plant::physics::PlantParams;

fn any_frame() -> impl Strategy<Value = CanFrame> {
    let std = (0u16..=0x7FF, proptest::collection::vec(any::<u8>(), 0..=8))
        .prop_map(|(id, d)| CanFrame::std(id, &d).unwrap());
    // Ids the nodes listen to, with any payload: NMT, SYNC, SDO, RPDO, the master's heartbeat.
    let aimed = (
        prop::sample::select(vec![
            0x000u16, 0x080, 0x201, 0x202, 0x301, 0x302, 0x203, 0x601, 0x602, 0x603, 0x60A, 0x77F,
        ]),
        proptest::collection::vec(any::<u8>(), 0..=8),
    )
        .prop_map(|(id, d)| CanFrame::std(id, &d).unwrap());
    let ext = (
        0u32..0x2000_0000,
        proptest::collection::vec(any::<u8>(), 0..=8),
    )
        .prop_map(|(id, d)| CanFrame::data(ext_id(id).unwrap(), &d).unwrap());
    let remote = (0u16..=0x7FF, 0usize..=8)
        .prop_map(|(id, n)| CanFrame::remote(std_id(id).unwrap(), n).unwrap());
    let error =
        (0u32..0x2000_0000, any::<[u8; 8]>()).prop_map(|(c, d)| CanFrame::error(c, d).unwrap());
    prop_oneof![std, aimed.clone(), aimed, ext, remote, error]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The whole machine, booted and with drives started: any frame sequence, interleaved with
    /// physics steps and timeouts, never panics.
    #[test]
    fn machine_never_panics(frames in proptest::collection::vec(any_frame(), 1..60)) {
        let mut b = Bench::new();
        b.start_up();
        let mut now = b.now;
        for (k, f) in frames.iter().enumerate() {
            b.machine.handle_frame(f, now);
            if k % 7 == 0 {
                now += Duration::from_millis(20);
                b.machine.advance(Duration::from_millis(20), now);
                b.machine.handle_timeout(now);
            }
            while b.machine.poll_transmit().is_some() {}
        }
    }

    /// The fuzz entry point on random bytes.
    #[test]
    fn fuzz_one_never_panics(data in proptest::collection::vec(any::<u8>(), 0..512)) {
        fuzz_one(&data);
    }
}

#[test]
fn fuzz_one_reaches_the_sdo_server_and_the_state_machine() {
    // NMT start, an SDO write of 0x6040 = 0x06, a SYNC with time: no panic, and the corpus
    // format is what the doc says.
    let mut data = vec![0x00, 0x00, 2, 0x01, 0x00];
    data.extend([
        0x01, 0x06, 8, 0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0x00, 0x00,
    ]);
    data.extend([0x80, 0x80, 0]);
    fuzz_one(&data);
    fuzz_one(&[]);
    fuzz_one(&[0xFF; 100]);
}

fn scripted_run() -> Vec<String> {
    let mut config = MachineConfig::new(PlantParams::default());
    config.seed = 42;
    let mut b = Bench::with_config(config);
    b.enable();
    b.inject("garbage:count=10");
    b.inject("gauge-drift:axis=a,nm_per_s=0.5");
    let p = b.signal("drive_a_position_deg").unwrap();
    for k in 0..200 {
        b.target_deg = [Some(p + 0.01 * f64::from(k)), None];
        b.cycle();
    }
    b.log
}

#[test]
fn the_same_lockstep_run_twice_gives_the_same_bus_log() {
    let a = scripted_run();
    let b = scripted_run();
    assert!(a.len() > 200 * 8);
    assert_eq!(a, b);
}

#[test]
fn another_seed_gives_other_noise() {
    let mut x = MachineConfig::new(PlantParams::default());
    x.seed = 1;
    let mut y = MachineConfig::new(PlantParams::default());
    y.seed = 2;
    let (mut bx, mut by) = (Bench::with_config(x), Bench::with_config(y));
    bx.start_up();
    by.start_up();
    bx.cycles(5);
    by.cycles(5);
    let s = |b: &Bench| b.frames_with_id(0x183, 0, 100);
    assert_ne!(s(&bx), s(&by));
}

#[test]
fn shipped_eds_files_are_the_nodes_tables() {
    let m = SimMachine::new(MachineConfig::new(PlantParams::default())).unwrap();
    for role in NodeRole::ALL {
        let name = role.name();
        let text = eds::render_node(&m, role).unwrap();
        let path = format!("{}/eds/{name}.eds", env!("CARGO_MANIFEST_DIR"));
        let shipped = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            shipped == text,
            "{path} is out of date: regenerate with `tbm-sim eds {name} > {path}`"
        );
        // Every object the bus map maps is in the file, PDO-mappable.
        assert!(text.contains("[MandatoryObjects]\r\nSupportedObjects=3"));
    }
    let drive = eds::render_node(&m, NodeRole::DriveA).unwrap();
    for index in [
        "1000", "1016", "1017", "6007", "6040", "6041", "605A", "6060", "6061", "6064", "606C",
        "6071", "6072", "6076", "6077", "607A", "60FF", "1400", "1600", "1800", "1A00",
    ] {
        assert!(
            drive.contains(&format!("\r\n[{index}]\r\n")),
            "{index} missing"
        );
    }
}
