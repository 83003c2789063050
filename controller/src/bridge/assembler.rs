//! One [`Sample`] per cycle from the PDOs of that cycle. A field whose PDO did not arrive in the
//! cycle stays `None` (stale); nothing is carried over from the previous cycle. Only the first
//! frame of each TPDO after the cycle's SYNC and before its close is taken: a second one is a
//! duplicate (a conflict when its values differ, before or after the close), one after the
//! close is late; all are counted ([`PdoCopies`]) and never used.

use firmware_bridge::cia402::{PowerState, Statusword};
use protocols::{DriveFeedback, DriveStatus, NodeState, PdoCopies, Sample};
use safety::{Axis, PerAxis};

use super::signals::{DriveSlots, Signals, Slot};
use crate::recorder::MAX_EXTRA;

/// The cycle's simulation-only values, in the order of [`Signals::sim_names`] (`None`: not
/// received this cycle, or on hardware).
pub type SimValues = [Option<f64>; MAX_EXTRA];

/// Builds the cycle's sample from PDO values.
#[derive(Debug, Clone)]
pub struct SampleAssembler {
    signals: Signals,
    sample: Sample,
    /// Simulation-only values, kept apart from the sample (never control or safety inputs).
    sim: SimValues,
    /// Bit i: `signals.expected_tpdos[i]` arrived since this cycle's SYNC.
    arrived: u64,
    /// Frames heard on `signals.expected_tpdos[i]` since this cycle's SYNC.
    heard: Vec<u32>,
    all: u64,
    /// Between `begin` and `close`: TPDOs are taken as the cycle's data.
    open: bool,
    /// Copies counted since the last `close`.
    copies: PdoCopies,
    /// The first foreign COB-ID since the last `close`.
    foreign: Option<u16>,
    /// The values (as bits) of each expected TPDO's first frame this cycle, to tell a
    /// conflicting duplicate from an identical one.
    first: Vec<[u64; 8]>,
}

/// The first 8 values of a PDO as bits (a PDO has at most 8 entries).
fn value_bits(values: &[f64]) -> [u64; 8] {
    let mut bits = [u64::MAX; 8];
    for (b, v) in bits.iter_mut().zip(values) {
        *b = v.to_bits();
    }
    bits
}

/// The drive status a statusword shows.
pub fn drive_status(statusword: u16) -> DriveStatus {
    match PowerState::from_statusword(Statusword::from_bits_retain(statusword)) {
        Some(PowerState::OperationEnabled) => DriveStatus::Enabled,
        Some(PowerState::QuickStopActive) => DriveStatus::QuickStop,
        Some(PowerState::Fault | PowerState::FaultReactionActive) => DriveStatus::Fault,
        _ => DriveStatus::Disabled,
    }
}

fn take(slot: Slot, cob_id: u16, values: &[f64]) -> Option<f64> {
    if slot.cob_id == cob_id {
        values.get(slot.position).copied().filter(|v| v.is_finite())
    } else {
        None
    }
}

fn drive_fields(fb: &mut DriveFeedback, slots: &DriveSlots, cob_id: u16, values: &[f64]) {
    if let Some(sw) = take(slots.statusword, cob_id, values) {
        fb.status = Some(drive_status(sw as u16));
    }
    if let Some(v) = take(slots.position_deg, cob_id, values) {
        fb.position_deg = Some(v);
    }
    if let Some(v) = take(slots.torque_nm, cob_id, values) {
        fb.torque_actual_nm = Some(v);
    }
    if let Some(v) = slots.velocity_deg_s.and_then(|s| take(s, cob_id, values)) {
        fb.velocity_deg_s = Some(v);
    }
}

impl SampleAssembler {
    /// An assembler for these signals (at most 64 expected TPDOs).
    pub fn new(signals: Signals) -> Self {
        let n = signals.expected_tpdos.len().min(64);
        let all = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        Self {
            signals,
            sample: Sample::default(),
            sim: [None; MAX_EXTRA],
            arrived: 0,
            heard: vec![0; n],
            all,
            open: false,
            copies: PdoCopies::default(),
            foreign: None,
            first: vec![[0; 8]; n],
        }
    }

    /// The resolved signals.
    pub fn signals(&self) -> &Signals {
        &self.signals
    }

    /// Start a new cycle: every field becomes stale until its PDO arrives.
    pub fn begin(&mut self, cycle: u64, t_s: f64) {
        self.sample = Sample {
            cycle,
            t_s,
            ..Sample::default()
        };
        self.sim = [None; MAX_EXTRA];
        self.arrived = 0;
        self.heard.fill(0);
        self.open = true;
    }

    /// Close the cycle: later TPDOs are copies until the next `begin`. Returns the sample with
    /// the copies counted since the last close.
    pub fn close(&mut self) -> &Sample {
        self.open = false;
        self.sample.pdo_copies = std::mem::take(&mut self.copies);
        self.sample.foreign_cob_id = self.foreign.take();
        &self.sample
    }

    /// Take the values of one received TPDO: only the first of its COB-ID after this cycle's
    /// SYNC, and only before the cycle closed. Any other is counted as a copy, never used.
    pub fn on_pdo(&mut self, cob_id: u16, values: &[f64]) {
        let s = &self.signals;
        if let Some(i) = s.expected_tpdos.iter().position(|c| *c == cob_id) {
            let bit = 1u64 << i.min(63);
            if let Some(n) = self.heard.get_mut(i) {
                *n = n.saturating_add(1);
                self.copies.most_of_one = self.copies.most_of_one.max(*n);
            }
            if self.arrived & bit != 0 {
                self.copies.duplicates += 1;
                self.copies.duplicate_cob_id.get_or_insert(cob_id);
                // Two values for one SYNC: a second sender, whether or not the cycle was
                // already closed (a closed cycle's sample is not changed any more).
                if self.first.get(i) != Some(&value_bits(values)) {
                    self.copies.conflicts += 1;
                    if self.open {
                        self.clear(cob_id);
                    }
                }
                return;
            }
            self.arrived |= bit;
            if let Some(f) = self.first.get_mut(i) {
                *f = value_bits(values);
            }
            if !self.open {
                self.copies.late += 1;
                return;
            }
        } else if !self.open {
            return;
        }
        let x = &mut self.sample;
        macro_rules! set {
            ($field:ident, $slot:expr) => {
                if let Some(v) = take($slot, cob_id, values) {
                    x.$field = Some(v);
                }
            };
        }
        set!(torque_a_nm, s.torque_a_nm);
        set!(torque_b_nm, s.torque_b_nm);
        set!(angle_a_deg, s.angle_a_deg);
        set!(angle_b_deg, s.angle_b_deg);
        set!(angle_s_deg, s.angle_s_deg);
        if let Some(slot) = s.lumbar_deg {
            set!(lumbar_deg, slot);
        }
        for (v, slot) in self.sim.iter_mut().zip(&s.sim_slots) {
            if let Some(x) = slot.and_then(|slot| take(slot, cob_id, values)) {
                *v = Some(x);
            }
        }
        if let Some(v) = take(s.estop, cob_id, values) {
            x.estop_pressed = Some(v != 0.0);
        }
        drive_fields(&mut x.drive_a, &s.drive_a, cob_id, values);
        drive_fields(&mut x.drive_b, &s.drive_b, cob_id, values);
    }

    /// Empty every field `cob_id` carries (its values this cycle are in conflict).
    fn clear(&mut self, cob_id: u16) {
        let s = &self.signals;
        let x = &mut self.sample;
        let on = |slot: Slot| slot.cob_id == cob_id;
        macro_rules! clear {
            ($($field:ident: $slot:expr),*) => {
                $(if on($slot) {
                    x.$field = None;
                })*
            };
        }
        clear!(
            torque_a_nm: s.torque_a_nm,
            torque_b_nm: s.torque_b_nm,
            angle_a_deg: s.angle_a_deg,
            angle_b_deg: s.angle_b_deg,
            angle_s_deg: s.angle_s_deg,
            estop_pressed: s.estop
        );
        if s.lumbar_deg.is_some_and(on) {
            x.lumbar_deg = None;
        }
        for (v, slot) in self.sim.iter_mut().zip(&s.sim_slots) {
            if slot.is_some_and(on) {
                *v = None;
            }
        }
        for (fb, slots) in [(&mut x.drive_a, &s.drive_a), (&mut x.drive_b, &s.drive_b)] {
            if on(slots.statusword) {
                fb.status = None;
            }
            if on(slots.position_deg) {
                fb.position_deg = None;
            }
            if on(slots.torque_nm) {
                fb.torque_actual_nm = None;
            }
            if slots.velocity_deg_s.is_some_and(on) {
                fb.velocity_deg_s = None;
            }
        }
    }

    /// Record the sensor node's heartbeat health.
    pub fn set_sensor_health(&mut self, heartbeat_ok: bool) {
        self.sample.sensor_heartbeat_ok = heartbeat_ok;
    }

    /// Record the drives' heartbeat health and any EMCY of this cycle.
    pub fn set_drive_health(
        &mut self,
        heartbeat_ok: PerAxis<bool>,
        emcy_code: PerAxis<Option<u16>>,
    ) {
        self.sample.drive_a.heartbeat_ok = heartbeat_ok[Axis::A];
        self.sample.drive_b.heartbeat_ok = heartbeat_ok[Axis::B];
        self.sample.drive_a.emcy_code = emcy_code[Axis::A];
        self.sample.drive_b.emcy_code = emcy_code[Axis::B];
    }

    /// Each drive's NMT state from its last heartbeat and its boot-ups since the start.
    pub fn set_drive_nmt(&mut self, nmt: PerAxis<Option<NodeState>>, boot_ups: PerAxis<u32>) {
        self.sample.drive_a.nmt = nmt[Axis::A];
        self.sample.drive_b.nmt = nmt[Axis::B];
        self.sample.drive_a.boot_ups = boot_ups[Axis::A];
        self.sample.drive_b.boot_ups = boot_ups[Axis::B];
    }

    /// A frame on one of the controller's own COB-IDs that it did not send (the first since the
    /// last close is kept, for the next sample: one heard before a SYNC counts for that cycle).
    pub fn on_foreign(&mut self, cob_id: u16) {
        self.foreign.get_or_insert(cob_id);
    }

    /// Whether every expected TPDO of this cycle has arrived.
    pub fn complete(&self) -> bool {
        self.arrived & self.all == self.all
    }

    /// The expected TPDOs that arrived this cycle (bit i: `signals.expected_tpdos[i]`).
    pub fn arrived(&self) -> u64 {
        self.arrived
    }

    /// Every expected TPDO (the mask [`Self::arrived`] reaches in a complete cycle).
    pub fn all(&self) -> u64 {
        self.all
    }

    /// Whether every TPDO of `mask` arrived this cycle.
    pub fn arrived_all_of(&self, mask: u64) -> bool {
        self.arrived & mask == mask
    }

    /// The sample so far.
    pub fn sample(&self) -> &Sample {
        &self.sample
    }

    /// The simulation-only values so far (for `samples.csv` only).
    pub fn sim_values(&self) -> &SimValues {
        &self.sim
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_bridge::busmap::BusMap;

    fn assembler() -> SampleAssembler {
        SampleAssembler::new(Signals::resolve(&BusMap::builtin(), true).unwrap())
    }

    #[test]
    fn fields_fill_from_their_pdos_and_nothing_is_carried_over() {
        let mut a = assembler();
        let s = a.signals().clone();
        a.begin(1, 0.02);
        assert!(!a.complete());
        // sensor TPDO1: torque_a, torque_b, angle_a, angle_b
        a.on_pdo(s.torque_a_nm.cob_id, &[12.5, -1.0, -50.0, 3.0]);
        assert_eq!(a.sample().torque_a_nm, Some(12.5));
        assert_eq!(a.sample().angle_a_deg, Some(-50.0));
        assert_eq!(a.sample().angle_s_deg, None, "its PDO has not arrived");
        a.on_pdo(s.drive_a.statusword.cob_id, &[0x0627 as f64, -50.1, 11.9]);
        assert_eq!(a.sample().drive_a.status, Some(DriveStatus::Enabled));
        assert_eq!(a.sample().drive_a.torque_actual_nm, Some(11.9));
        a.begin(2, 0.04);
        assert_eq!(
            a.sample().torque_a_nm,
            None,
            "stale in the next cycle until it arrives again"
        );
        assert_eq!(a.sample().cycle, 2);
    }

    #[test]
    fn only_the_first_frame_of_a_tpdo_after_sync_is_taken_and_copies_are_counted() {
        let mut a = assembler();
        let s = a.signals().clone();
        let gauge = s.torque_a_nm.cob_id;
        a.begin(1, 0.02);
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]);
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]); // a replay of the same frame
        assert_eq!(a.sample().torque_a_nm, Some(12.5));
        let closed = *a.close();
        assert_eq!(closed.pdo_copies.duplicates, 1);
        assert_eq!(closed.pdo_copies.duplicate_cob_id, Some(gauge));
        assert_eq!(closed.pdo_copies.conflicts, 0);
        assert_eq!(closed.pdo_copies.most_of_one, 2);
        // After the close and before the next SYNC: a copy of the same TPDO is a duplicate, the
        // first frame of one that had not arrived is late; neither is used, now or later.
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]);
        a.on_pdo(s.angle_s_deg.cob_id, &[7.0; 8]);
        assert_eq!(a.sample().angle_s_deg, None);
        a.begin(2, 0.04);
        assert_eq!(a.sample().torque_a_nm, None);
        assert_eq!(a.sample().angle_s_deg, None);
        a.on_pdo(gauge, &[13.0, -1.0, -50.0, 3.0]);
        let next = *a.close();
        assert_eq!(next.torque_a_nm, Some(13.0));
        assert_eq!(next.pdo_copies.duplicates, 1);
        assert_eq!(next.pdo_copies.late, 1);
        assert_eq!(next.pdo_copies.conflicts, 0);
        assert_eq!(
            next.pdo_copies.most_of_one, 3,
            "the third gauge frame after SYNC 1 (counted before SYNC 2 reset it)"
        );
        // A clean cycle counts none.
        a.begin(3, 0.06);
        assert!(a.close().pdo_copies.is_empty());
    }

    #[test]
    fn a_conflicting_duplicate_empties_the_fields_of_its_tpdo_an_identical_one_does_not() {
        let mut a = assembler();
        let s = a.signals().clone();
        let gauge = s.torque_a_nm.cob_id;
        a.begin(1, 0.02);
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]);
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]);
        assert_eq!(a.sample().torque_a_nm, Some(12.5));
        a.on_pdo(s.drive_a.statusword.cob_id, &[0x0627 as f64, -50.1, 11.9]);
        a.on_pdo(gauge, &[0.0, -1.0, -50.0, 3.0]);
        let x = *a.close();
        assert_eq!(x.torque_a_nm, None, "which torque is real is unknown");
        assert_eq!(x.angle_a_deg, None);
        assert_eq!(x.drive_a.torque_actual_nm, Some(11.9), "another TPDO");
        assert_eq!(x.pdo_copies.duplicates, 2);
        assert_eq!(x.pdo_copies.conflicts, 1);
    }

    #[test]
    fn a_differing_copy_after_the_close_is_a_conflict_of_the_next_sample_and_changes_nothing() {
        let mut a = assembler();
        let gauge = a.signals().torque_a_nm.cob_id;
        a.begin(1, 0.02);
        a.on_pdo(gauge, &[12.5, -1.0, -50.0, 3.0]);
        let closed = *a.close();
        assert_eq!(closed.pdo_copies.conflicts, 0);
        // A second sender's gauge frame for the same SYNC, heard after the close.
        a.on_pdo(gauge, &[-77.77, -1.0, -50.0, 3.0]);
        assert_eq!(
            a.sample().torque_a_nm,
            Some(12.5),
            "the closed sample stays"
        );
        a.begin(2, 0.04);
        a.on_pdo(gauge, &[12.6, -1.0, -50.0, 3.0]);
        let next = *a.close();
        assert_eq!(next.torque_a_nm, Some(12.6));
        assert_eq!(next.pdo_copies.duplicates, 1);
        assert_eq!(next.pdo_copies.conflicts, 1);
        assert_eq!(next.pdo_copies.duplicate_cob_id, Some(gauge));
    }

    #[test]
    fn complete_when_every_expected_tpdo_arrived() {
        let mut a = assembler();
        a.begin(0, 0.0);
        for cob in a.signals().expected_tpdos.clone() {
            assert!(!a.complete());
            a.on_pdo(cob, &[0.0; 8]);
        }
        assert!(a.complete());
    }

    #[test]
    fn non_finite_values_are_stale_not_numbers() {
        let mut a = assembler();
        let s = a.signals().clone();
        a.begin(0, 0.0);
        a.on_pdo(s.torque_a_nm.cob_id, &[f64::NAN, 0.0, f64::INFINITY, 0.0]);
        assert_eq!(a.sample().torque_a_nm, None);
        assert_eq!(a.sample().angle_a_deg, None);
    }

    /// The instrument's `sim_` values go to [`SampleAssembler::sim_values`] only: the sample (what
    /// the protocol and the supervisor see) is the same with or without them; on hardware (no
    /// simulation-only nodes) they stay empty; they are stale in the next cycle.
    #[test]
    fn sim_values_are_recorded_apart_from_the_sample() {
        let map = BusMap::builtin();
        let r = map.signal("sim_l45_shear_n").unwrap();
        let instrument = [-25.0, 250.0, 33.0, 15.0];
        let mut a = assembler();
        let mut without = assembler();
        a.begin(1, 0.02);
        without.begin(1, 0.02);
        a.on_pdo(r.cob_id, &instrument);
        without.on_pdo(r.cob_id, &[-25.0, f64::NAN, f64::NAN, f64::NAN]);
        assert_eq!(
            a.sample(),
            without.sample(),
            "sim_ values never enter the sample"
        );
        assert_eq!(a.sample().lumbar_deg, Some(-25.0));
        assert_eq!(
            &a.sim_values()[..4],
            &[Some(250.0), Some(33.0), Some(15.0), None]
        );
        a.begin(2, 0.04);
        assert!(
            a.sim_values().iter().all(Option::is_none),
            "stale next cycle"
        );
        let mut hw = SampleAssembler::new(Signals::resolve(&map, false).unwrap());
        hw.begin(1, 0.02);
        hw.on_pdo(r.cob_id, &instrument);
        assert!(
            hw.sim_values().iter().all(Option::is_none),
            "empty on hardware"
        );
        assert_eq!(hw.sample().lumbar_deg, None);
    }

    #[test]
    fn statusword_maps_to_drive_status() {
        assert_eq!(drive_status(0x0627), DriveStatus::Enabled);
        assert_eq!(drive_status(0x0607), DriveStatus::QuickStop);
        assert_eq!(drive_status(0x0608), DriveStatus::Fault);
        assert_eq!(drive_status(0x0640), DriveStatus::Disabled);
        assert_eq!(drive_status(0x0621), DriveStatus::Disabled);
    }
}
