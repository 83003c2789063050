//! The controller of the trunk-bending machine: what `tbm` is made of.
//!
//! - [`bridge`]: PDO values to one `Sample` per cycle, drive commands to RPDO values.
//! - [`control`]: the control core: CANopen master, drive links, bring-up, one sample per cycle.
//! - [`doctor`]: `tbm doctor`'s judgement of the host (PREEMPT_RT, limits, the CAN interface).
//! - [`executor`]: each cycle: protocol step, supervisor, recorder, live state, operator commands.
//! - [`rt`]: clocks, absolute-deadline pacing, the real-time thread.
//! - [`plant`]: the simulated plant embedded on a private virtual bus when no machine is found
//!   (cargo feature `embedded-plant`, on by default).
//! - [`probe`]: hardware or simulation: listen for the machine's heartbeats on SocketCAN.
//! - [`scan`]: `tbm bus scan`: the nodes that answer, their identity, against the bus map.
//! - [`recorder`]: the trial folder (`samples.csv`, `trial.json`, `events.jsonl`, `bus.log`),
//!   written off the real-time thread.
//!
//! The binary (`src/main.rs`) is a thin shell over these modules and the other crates: the
//! safety supervisor is `safety`, the wire to the operators `ipc`, the terminal UI `tui`, the
//! analysis behind `tbm analyze` `analysis`.
#![deny(missing_docs)]

pub mod bridge;
pub mod commission;
pub mod control;
pub mod doctor;
pub mod executor;
#[cfg(feature = "embedded-plant")]
pub mod plant;
#[cfg(not(feature = "embedded-plant"))]
#[path = "plant_absent.rs"]
pub mod plant;
pub mod probe;
pub mod recorder;
pub mod rt;
pub mod scan;

#[cfg(test)]
mod one_source_of_each_fact {
    //! The machine's facts that live in more than one form (the paper's constant, the bus map's
    //! raw value, a transport's default) are tied to their one source here.

    use std::time::Duration;

    use firmware_bridge::{busmap::BusMap, canopen::sync::DEFAULT_SYNC_PERIOD};
    use protocols::{protocol::limits::TORQUE_LIMIT_A_NM, sample::SAMPLE_PERIOD_S};

    /// The drive's torque unit in the bus map: N m per per mille of rated torque.
    fn torque_scale(map: &BusMap, signal: &str) -> f64 {
        map.signals()
            .into_iter()
            .find(|(e, _)| e.signal == signal)
            .map(|(e, _)| e.scale)
            .expect("the signal is in the bus map")
    }

    #[test]
    fn the_bus_maps_drive_limit_is_the_papers_80_nm() {
        let map = BusMap::builtin();
        let node = map
            .node(firmware_bridge::busmap::NodeRole::DriveA)
            .expect("drive A");
        let permille = node.drive.as_ref().expect("a drive").max_torque_permille;
        let limit_nm = f64::from(permille) * torque_scale(&map, "drive_a_torque_nm");
        assert!(
            (limit_nm - TORQUE_LIMIT_A_NM).abs() < 1e-9,
            "{limit_nm} N m"
        );
        assert_eq!(safety::TORQUE_A_HARD_MAX_NM, TORQUE_LIMIT_A_NM);
        assert_eq!(
            safety::Limits::default().axis_a.torque_limit_nm,
            TORQUE_LIMIT_A_NM
        );
    }

    #[test]
    fn the_sync_period_is_the_papers_50_hz() {
        let period = Duration::from_secs_f64(SAMPLE_PERIOD_S);
        assert_eq!(DEFAULT_SYNC_PERIOD, period);
        let map = BusMap::builtin();
        assert_eq!(
            Duration::from_millis(u64::from(map.master.sync_period_ms)),
            period
        );
    }
}
