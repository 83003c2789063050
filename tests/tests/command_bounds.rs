//! Whatever the protocol, its parameters and the virtual subject: no command frame the
//! controller puts on the bus asks for more than the limits (read back from the trial's
//! `bus.log`, i.e. from the frames themselves).

use proptest::prelude::*;
use system_tests::{Rig, write_file};

/// Default limits (controller/src/safety/limits.rs): |M_A| <= 80 N m, |M_B| <= 40 N m,
/// phi_A in [-120, 0] deg.
const TORQUE_A_MAX_NM: f64 = 80.0;
const TORQUE_B_MAX_NM: f64 = 40.0;
/// RPDO1 of drive A/B (bus map): target position i32 (360/409600 deg), target torque i16
/// (0.1 N m), controlword u16.
const RPDO1_A: &str = "201#";
const RPDO1_B: &str = "202#";
const DEG_PER_INC: f64 = 360.0 / 409_600.0;

fn check_commands(bus_log: &str) -> Result<usize, String> {
    let mut n = 0;
    for line in bus_log.lines() {
        let Some(frame) = line.split_whitespace().nth(2) else {
            continue;
        };
        let (is_a, hex) = if let Some(h) = frame.strip_prefix(RPDO1_A) {
            (true, h)
        } else if let Some(h) = frame.strip_prefix(RPDO1_B) {
            (false, h)
        } else {
            continue;
        };
        let b: Vec<u8> = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
            .collect();
        if b.len() < 6 {
            return Err(format!("short RPDO {line}"));
        }
        let pos_deg = f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])) * DEG_PER_INC;
        let torque_nm = f64::from(i16::from_le_bytes([b[4], b[5]])) * 0.1;
        let limit = if is_a {
            TORQUE_A_MAX_NM
        } else {
            TORQUE_B_MAX_NM
        };
        if torque_nm.abs() > limit + 1e-9 {
            return Err(format!("torque {torque_nm} N m beyond {limit}: {line}"));
        }
        if is_a && !(-120.0 - 1e-3..=1e-3).contains(&pos_deg) && pos_deg != 0.0 {
            return Err(format!(
                "position target {pos_deg} deg outside the machine range: {line}"
            ));
        }
        n += 1;
    }
    Ok(n)
}

fn protocol() -> impl Strategy<Value = (String, Vec<String>)> {
    prop_oneof![
        // Up to the limits in force (80 N m, 20 deg/s): a protocol beyond them is refused at the
        // start (protocols_lockstep's `a_velocity_beyond_the_limits_is_refused_before_the_start`),
        // and the command filter's own clamping is covered by the safety crate's property tests.
        (1.0f64..=79.0, 1.0f64..=20.0).prop_map(|(peak, rate)| (
            format!("protocol = \"torque_ramp\"\npeak_nm = {peak:.2}\nrate_nm_s = {rate:.2}\nsettle_s = 0.5\n"),
            vec![]
        )),
        (2.0f64..=20.0, 20.0f64..=100.0, -45.0f64..=-30.0).prop_map(|(v, amp, rom)| (
            format!("protocol = \"cyclic_flexion\"\nvelocity_deg_s = {v:.2}\namplitude_pct = {amp:.1}\nrepetitions = 1\n"),
            vec![format!("--rom-flexion-deg={rom:.2}")]
        )),
        (0.2f64..=1.0).prop_map(|h| (
            format!("protocol = \"static_hold\"\nrepetitions = 1\nhold_s = {h:.2}\nrest_s = 0.2\n"),
            vec![]
        )),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    #[test]
    fn no_command_frame_exceeds_the_limits(
        (toml, extra) in protocol(),
        subject in prop_oneof![Just("default"), Just("stiff"), Just("soft"), Just("long")],
    ) {
        let rig = Rig::start("bounds", &["--subject", subject]).unwrap();
        let file = write_file(&rig.out, "p.toml", &toml);
        let mut args = vec![file.clone(), "--subject".into(), "bounds".into()];
        args.extend(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let r = rig.run_tbm(&args).unwrap();
        prop_assert_eq!(r.trials.len(), 1, "{}", r.stderr);
        let log = std::fs::read_to_string(r.trials[0].0.join("bus.log")).unwrap();
        let n = check_commands(&log).map_err(TestCaseError::fail)?;
        prop_assert!(n > 10, "too few command frames: {}", n);
    }
}
