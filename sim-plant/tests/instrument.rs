//! The simulation-only instrument node carries the physics' lumbar angle and L4/5 loads
//! (DESIGN.md "Virtual plant"): 0x2000:1..4 in its TPDO1 (0x18A), at the bus map's scaling.

mod common;

use common::Bench;

fn i16_at(f: &firmware_bridge::frame::CanFrame, byte: usize) -> f64 {
    let p = f.payload();
    f64::from(i16::from_le_bytes([p[byte], p[byte + 1]]))
}

/// Each SYNC the instrument sends the state the last physics step left: lumbar angle
/// (0.01 deg), disc compression (N), disc shear (N) and L4/5 moment (0.01 N m), each equal to
/// the physics' output at the bus resolution; the shear is the physics' own, not a zero.
#[test]
fn instrument_reports_the_l45_loads_of_the_physics() {
    let mut b = Bench::new();
    b.enable();
    b.cycles(20);
    let mut shear_seen = 0.0f64;
    for _ in 0..30 {
        let o = *b.machine.outputs();
        b.cycle();
        let f = b.frames_with_id(0x18A, b.cycle, b.cycle + 1);
        assert_eq!(f.len(), 1, "one instrument TPDO per SYNC");
        let f = f[0];
        assert_eq!(i16_at(&f, 0), (o.lumbar_angle_deg / 0.01).round());
        assert_eq!(i16_at(&f, 2), o.l45_ivd_compression_n.round());
        assert_eq!(i16_at(&f, 4), o.l45_ivd_shear_n.round());
        assert_eq!(i16_at(&f, 6), (o.l45_torque_nm / 0.01).round());
        shear_seen = shear_seen.max(i16_at(&f, 4).abs());
    }
    assert!(
        shear_seen >= 1.0,
        "the bus shows the disc's shear: {shear_seen} N"
    );
    // The bus map names the shear signal of the simulation-only node.
    let map = firmware_bridge::busmap::BusMap::builtin();
    let s = map.signal("sim_l45_shear_n").expect("shear in the bus map");
    assert_eq!(s.cob_id, 0x18A);
}
