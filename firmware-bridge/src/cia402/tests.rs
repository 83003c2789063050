//! The drive client and the start-up sequence against a tiny drive that executes the same
//! transition table, in lock-step (one 20 ms cycle per step).

use std::collections::HashMap;
use std::time::Duration;

use super::drive::{DEFAULT_TRANSITION_TIMEOUT, MODE_READ_ATTEMPTS, next_command};
use super::startup::same_value;
use super::*;
use crate::busmap::NodeRole;
use crate::canopen::sdo::{SdoDone, SdoError, SdoEvent, SdoOp, TransferId};
use crate::canopen::{NodeId, ObjectAddress};

const CYCLE: Duration = Duration::from_millis(20);

/// A drive: the table, the fault-reset edge, a mode object whose display follows after
/// `mode_lag` reads, and an object dictionary for start-up.
struct TestDrive {
    state: PowerState,
    last_cw: Controlword,
    mode: i8,
    display: i8,
    mode_lag: usize,
    /// The display never follows (a drive that refuses the mode).
    stubborn: bool,
    od: HashMap<ObjectAddress, Vec<u8>>,
    controlwords: Vec<u16>,
}

impl TestDrive {
    fn new(state: PowerState) -> Self {
        Self {
            state,
            last_cw: Controlword::empty(),
            mode: 0,
            display: 0,
            mode_lag: 0,
            stubborn: false,
            od: HashMap::new(),
            controlwords: vec![],
        }
    }

    fn statusword(&self) -> u16 {
        (self.state.statusword() | Statusword::REMOTE).bits()
    }

    fn apply(&mut self, cw: Controlword) {
        self.controlwords.push(cw.bits());
        if let Some(c) = Command::decode(cw, self.last_cw)
            && let Some(t) = transition(self.state, Trigger::Command(c))
        {
            self.state = t.to;
        }
        self.last_cw = cw;
        // Automatic transitions take one cycle.
        if let Some(t) = transition(self.state, Trigger::Automatic)
            && matches!(
                self.state,
                PowerState::NotReadyToSwitchOn | PowerState::FaultReactionActive
            )
        {
            self.state = t.to;
        }
    }

    fn fault(&mut self) {
        if let Some(t) = transition(self.state, Trigger::Fault) {
            self.state = t.to;
        }
    }

    fn sdo(&mut self, op: SdoOp) -> SdoEvent {
        let object = op.object();
        let result = match op {
            SdoOp::Write {
                object: ObjectAddress { index: 0x6060, .. },
                data,
            } => {
                self.mode = data[0] as i8;
                Ok(SdoDone::Written)
            }
            SdoOp::Read {
                object: ObjectAddress { index: 0x6061, .. },
            } => {
                if self.mode_lag > 0 {
                    self.mode_lag -= 1;
                } else if !self.stubborn {
                    self.display = self.mode;
                }
                Ok(SdoDone::Read(vec![self.display as u8]))
            }
            SdoOp::Write { data, .. } => {
                self.od.insert(object, data);
                Ok(SdoDone::Written)
            }
            SdoOp::Read { .. } => self
                .od
                .get(&object)
                .cloned()
                .map(SdoDone::Read)
                .ok_or(SdoError::Aborted(crate::canopen::sdo::AbortCode::NoObject)),
        };
        SdoEvent {
            id: TransferId(0),
            node: NodeId::new(1).unwrap(),
            object,
            result,
        }
    }
}

/// One cycle: statusword in, SDO accesses served, controlword out.
fn cycle(c: &mut DriveClient, d: &mut TestDrive, now: Duration, events: &mut Vec<DriveEvent>) {
    c.handle_statusword(d.statusword(), now);
    while let Some(op) = c.poll_sdo() {
        let ev = d.sdo(op);
        assert!(c.handle_sdo(&ev, now));
    }
    c.handle_timeout(now);
    let cw = c.controlword();
    d.apply(cw);
    events.extend(std::iter::from_fn(|| c.poll_event()));
}

fn run_until_reached(
    c: &mut DriveClient,
    d: &mut TestDrive,
    now: &mut Duration,
    max_cycles: usize,
) -> Vec<DriveEvent> {
    let mut events = vec![];
    for _ in 0..max_cycles {
        cycle(c, d, *now, &mut events);
        *now += CYCLE;
        if c.is_reached() {
            // One more statusword so the client sees the drive hold.
            cycle(c, d, *now, &mut events);
            return events;
        }
    }
    events
}

#[test]
fn from_every_state_to_enabled_and_back() {
    for start in PowerState::ALL {
        for mode in [
            Mode::ProfilePosition,
            Mode::CyclicSyncPosition,
            Mode::CyclicSyncVelocity,
            Mode::CyclicSyncTorque,
        ] {
            let mut d = TestDrive::new(start);
            d.mode_lag = 2;
            let mut c = DriveClient::new(mode, DEFAULT_TRANSITION_TIMEOUT);
            let mut now = Duration::from_secs(3);
            c.set_goal(Goal::Enabled, now);
            let ev = run_until_reached(&mut c, &mut d, &mut now, 20);
            assert_eq!(d.state, PowerState::OperationEnabled, "from {start}");
            assert_eq!(c.confirmed_mode(), Some(mode));
            assert!(ev.contains(&DriveEvent::GoalReached(Goal::Enabled)));
            assert!(ev.contains(&DriveEvent::ModeConfirmed(mode)));
            assert!(!ev.iter().any(|e| matches!(e, DriveEvent::Stuck { .. })));
            // Halt never set unless asked.
            assert!(d.controlwords.iter().all(|cw| cw & 0x100 == 0));

            c.set_goal(Goal::Disabled, now);
            let ev = run_until_reached(&mut c, &mut d, &mut now, 20);
            assert_eq!(d.state, PowerState::SwitchOnDisabled, "back from {start}");
            assert!(ev.contains(&DriveEvent::GoalReached(Goal::Disabled)));
        }
    }
}

#[test]
fn enabling_waits_for_the_mode_read_back() {
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    d.mode_lag = 5;
    let mut c = DriveClient::new(Mode::CyclicSyncTorque, DEFAULT_TRANSITION_TIMEOUT);
    let mut now = Duration::ZERO;
    c.set_goal(Goal::Enabled, now);
    // The test drive answers SDO at once, so lag is counted in reads; the client holds
    // Switched on (0x07) until 0x6061 shows 10.
    let ev = run_until_reached(&mut c, &mut d, &mut now, 20);
    let pos = |e: &DriveEvent| ev.iter().position(|x| x == e).unwrap();
    assert!(
        pos(&DriveEvent::ModeConfirmed(Mode::CyclicSyncTorque))
            < pos(&DriveEvent::GoalReached(Goal::Enabled))
    );
    assert_eq!(d.display, 10);
}

#[test]
fn mode_mismatch_is_reported_and_the_drive_stays_switched_on() {
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    d.stubborn = true;
    d.display = 1;
    let mut c = DriveClient::new(Mode::CyclicSyncTorque, DEFAULT_TRANSITION_TIMEOUT);
    let mut now = Duration::ZERO;
    c.set_goal(Goal::Enabled, now);
    let ev = run_until_reached(&mut c, &mut d, &mut now, 100);
    assert!(ev.contains(&DriveEvent::ModeMismatch {
        requested: Mode::CyclicSyncTorque,
        displayed: 1
    }));
    assert_eq!(d.state, PowerState::SwitchedOn);
    assert!(ev.contains(&DriveEvent::Stuck {
        goal: Goal::Enabled,
        state: Some(PowerState::SwitchedOn)
    }));
    // Stuck is reported once.
    assert_eq!(
        ev.iter()
            .filter(|e| matches!(e, DriveEvent::Stuck { .. }))
            .count(),
        1
    );
    let _ = MODE_READ_ATTEMPTS;
}

#[test]
fn fault_reset_is_a_rising_edge() {
    let mut d = TestDrive::new(PowerState::Fault);
    d.last_cw = Controlword::FAULT_RESET; // bit 7 was left high by someone
    let mut c = DriveClient::new(Mode::CyclicSyncPosition, DEFAULT_TRANSITION_TIMEOUT);
    let mut now = Duration::ZERO;
    c.set_goal(Goal::Disabled, now);
    // The client's first word is bit 7 high; the drive ignores it (no edge for it)...
    let ev = run_until_reached(&mut c, &mut d, &mut now, 10);
    assert_eq!(d.state, PowerState::SwitchOnDisabled);
    assert!(ev.contains(&DriveEvent::GoalReached(Goal::Disabled)));
    // ...then low, then high again: the reset happens on that edge.
    assert_eq!(&d.controlwords[..3], &[0x80, 0x00, 0x80]);
}

#[test]
fn a_fault_after_enabling_is_not_reset_by_the_client() {
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    let mut c = DriveClient::new(Mode::CyclicSyncTorque, DEFAULT_TRANSITION_TIMEOUT);
    let mut now = Duration::ZERO;
    c.set_goal(Goal::Enabled, now);
    run_until_reached(&mut c, &mut d, &mut now, 20);
    assert!(c.is_reached());
    d.fault();
    let mut ev = vec![];
    for _ in 0..20 {
        cycle(&mut c, &mut d, now, &mut ev);
        now += CYCLE;
    }
    assert_eq!(d.state, PowerState::Fault);
    assert!(ev.contains(&DriveEvent::Faulted));
    assert!(ev.contains(&DriveEvent::GoalLost {
        goal: Goal::Enabled,
        state: PowerState::FaultReactionActive
    }));
    assert!(d.controlwords.iter().rev().take(19).all(|cw| *cw == 0x00));
    // Only a new goal resets it.
    c.set_goal(Goal::Enabled, now);
    run_until_reached(&mut c, &mut d, &mut now, 20);
    assert_eq!(d.state, PowerState::OperationEnabled);
}

#[test]
fn quick_stop_and_halt() {
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    let mut c = DriveClient::new(Mode::CyclicSyncVelocity, DEFAULT_TRANSITION_TIMEOUT);
    let mut now = Duration::ZERO;
    c.set_goal(Goal::Enabled, now);
    run_until_reached(&mut c, &mut d, &mut now, 20);
    c.set_halt(true);
    assert_eq!(c.controlword().bits(), 0x010F);
    c.set_halt(false);
    c.set_goal(Goal::QuickStop, now);
    let ev = run_until_reached(&mut c, &mut d, &mut now, 5);
    assert_eq!(d.state, PowerState::QuickStopActive);
    assert!(ev.contains(&DriveEvent::GoalReached(Goal::QuickStop)));
    assert_eq!(c.controlword().bits(), 0x02);
}

#[test]
fn undefined_statusword_is_an_event_not_a_panic() {
    let mut c = DriveClient::new(Mode::CyclicSyncTorque, DEFAULT_TRANSITION_TIMEOUT);
    c.handle_statusword(0x0001, Duration::ZERO);
    c.handle_statusword(0x0001, CYCLE);
    let ev: Vec<_> = std::iter::from_fn(|| c.poll_event()).collect();
    assert_eq!(ev, [DriveEvent::UndefinedStatusword(1)]);
    assert_eq!(c.controlword().bits(), 0x00);
}

/// Every command the planner gives is a legal transition from the state, or a hold in a
/// state the goal accepts or waits in.
#[test]
fn planner_uses_only_table_transitions() {
    for state in PowerState::ALL {
        for goal in [Goal::Disabled, Goal::Enabled, Goal::QuickStop] {
            for mode_ok in [false, true] {
                let cmd = next_command(Some(state), goal, mode_ok);
                let legal = transition(state, Trigger::Command(cmd)).is_some();
                let hold = matches!(
                    (state, cmd),
                    (PowerState::NotReadyToSwitchOn, Command::DisableVoltage)
                        | (PowerState::FaultReactionActive, Command::DisableVoltage)
                        | (PowerState::SwitchOnDisabled, Command::DisableVoltage)
                        | (PowerState::SwitchedOn, Command::SwitchOn)
                        | (PowerState::OperationEnabled, Command::EnableOperation)
                        | (PowerState::QuickStopActive, Command::QuickStop)
                        | (PowerState::Fault, Command::DisableVoltage)
                );
                assert!(legal || hold, "{state} {goal:?} -> {cmd:?}");
            }
        }
    }
}

fn startup_config() -> StartupConfig {
    StartupConfig {
        master: NodeId::new(127).unwrap(),
        consumer_time_ms: 300,
        producer_time_ms: 100,
        max_torque_permille: 800,
        quick_stop_option: 2,
        abort_connection_option: 3,
        mode: Mode::CyclicSyncTorque,
        position_limits_inc: None,
        following_error_window_inc: None,
    }
}

fn run_startup(s: &mut Startup, d: &mut TestDrive) {
    for _ in 0..100 {
        let Some(op) = s.poll_sdo() else { break };
        assert!(s.poll_sdo().is_none(), "one access at a time");
        let ev = d.sdo(op);
        assert!(s.handle_sdo(&ev, Duration::ZERO));
    }
}

#[test]
fn startup_writes_and_reads_back() {
    let steps = startup_steps(&startup_config());
    let objects: Vec<_> = steps.iter().map(|s| s.object).collect();
    assert_eq!(
        objects,
        [
            (0x6072, 0),
            (0x605A, 0),
            (0x6007, 0),
            (0x1016, 1),
            (0x1017, 0),
            (0x6060, 0)
        ]
        .map(|(index, sub)| ObjectAddress::new(index, sub))
    );
    assert_eq!(steps[3].value, 0x007F_012Cu32.to_le_bytes());
    let mut s = Startup::new(steps);
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    run_startup(&mut s, &mut d);
    assert_eq!(s.status(), &StartupStatus::Done);
    assert_eq!(d.od[&ObjectAddress::new(0x6072, 0)], 800u16.to_le_bytes());
    assert_eq!(d.display, 10);
}

#[test]
fn startup_mismatch_is_a_typed_error() {
    let mut s = Startup::new(startup_steps(&startup_config()));
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    // The drive clamps max torque to 500 per mille.
    let op = s.poll_sdo().unwrap();
    let _ = d.sdo(op.clone());
    d.od.insert(ObjectAddress::new(0x6072, 0), 500u16.to_le_bytes().to_vec());
    assert!(s.handle_sdo(
        &SdoEvent {
            id: TransferId(0),
            node: NodeId::new(1).unwrap(),
            object: ObjectAddress::new(0x6072, 0),
            result: Ok(SdoDone::Written)
        },
        Duration::ZERO
    ));
    run_startup(&mut s, &mut d);
    assert_eq!(
        s.status(),
        &StartupStatus::Failed(StartupError::Mismatch {
            what: "max torque",
            object: ObjectAddress::new(0x6072, 0),
            wrote: vec![0x20, 0x03],
            read: vec![0xF4, 0x01],
        })
    );
}

#[test]
fn startup_sdo_failure_names_the_step() {
    let mut s = Startup::new(startup_steps(&startup_config()));
    let _ = s.poll_sdo();
    let abort = crate::canopen::sdo::AbortCode::DeviceState;
    let ev = SdoEvent {
        id: TransferId(0),
        node: NodeId::new(1).unwrap(),
        object: ObjectAddress::new(0x6072, 0),
        result: Err(SdoError::Aborted(abort)),
    };
    // An event for another object is not the start-up's.
    let other = SdoEvent {
        object: ObjectAddress::new(0x2000, 0),
        ..ev.clone()
    };
    assert!(!s.handle_sdo(&other, Duration::ZERO));
    assert!(s.handle_sdo(&ev, Duration::ZERO));
    match s.status() {
        StartupStatus::Failed(e) => {
            assert_eq!(
                e.to_string(),
                "max torque (0x6072:0): server aborted: 0x08000022 (data cannot be transferred in the present device state)"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(s.poll_sdo().is_none());
}

#[test]
fn read_back_comparison() {
    assert!(same_value(&[1, 2], &[1, 2]));
    assert!(same_value(&[1, 2], &[1, 2, 0, 0]));
    assert!(same_value(&[0xFE, 0xFF], &[0xFE, 0xFF, 0xFF, 0xFF]));
    assert!(same_value(&[0xFE, 0xFF], &[0xFE, 0xFF, 0x00, 0x00]));
    assert!(!same_value(&[1, 2], &[1, 3]));
    assert!(!same_value(&[1, 2], &[1, 2, 1, 0]));
    assert!(!same_value(&[1], &[]));
}

/// The whole master side over frames, in lock-step: bus map -> master, start-up sequence,
/// NMT start, drive client to Operation enabled in CST and back, against a drive emulated
/// with the same codecs and transition table.
mod over_the_bus {
    use super::*;
    use crate::busmap::BusMap;
    use crate::canopen::heartbeat::HeartbeatEvent;
    use crate::canopen::nmt::{NmtCommand, NmtState, NmtTarget, decode_nmt, encode_heartbeat};
    use crate::canopen::sdo::{InitData, SdoRequest, SdoResponse};
    use crate::canopen::{Master, MasterEvent};
    use crate::frame::CanFrame;

    struct BusDrive {
        node: NodeId,
        nmt: NmtState,
        inner: TestDrive,
        tpdo: crate::canopen::pdo::PdoMapping,
        rpdo: crate::canopen::pdo::PdoMapping,
        out: Vec<CanFrame>,
        booted: bool,
    }

    impl BusDrive {
        fn handle(&mut self, f: &CanFrame) {
            let payload = f.payload();
            match f.std_id() {
                Some(0x000) => {
                    if let Ok((NmtCommand::Start, NmtTarget::All)) = decode_nmt(payload) {
                        self.nmt = NmtState::Operational;
                    }
                }
                Some(0x080) if self.nmt == NmtState::Operational => {
                    let sw = f64::from(self.inner.statusword());
                    let bytes = self.tpdo.pack(&[sw, 0.0, 0.0]).unwrap();
                    self.out
                        .push(CanFrame::std(0x181, bytes.as_bytes()).unwrap());
                }
                Some(0x201) if self.nmt == NmtState::Operational => {
                    let v = self.rpdo.unpack(payload).unwrap();
                    self.inner.apply(Controlword::from_bits_retain(v[2] as u16));
                }
                Some(0x601) => {
                    let op = match SdoRequest::decode(payload).unwrap() {
                        SdoRequest::InitiateUpload { object } => SdoOp::Read { object },
                        SdoRequest::InitiateDownload {
                            object,
                            data: InitData::Expedited { data, len },
                        } => SdoOp::Write {
                            object,
                            data: data[..usize::from(len.unwrap_or(4))].to_vec(),
                        },
                        other => panic!("{other:?}"),
                    };
                    let ev = self.inner.sdo(op);
                    let object = ev.object;
                    let r = match ev.result {
                        Ok(SdoDone::Written) => SdoResponse::InitiateDownload { object },
                        Ok(SdoDone::Read(d)) => SdoResponse::InitiateUpload {
                            object,
                            data: InitData::expedited(&d).unwrap(),
                        },
                        Err(_) => SdoResponse::Abort {
                            object,
                            code: crate::canopen::sdo::AbortCode::NoObject,
                        },
                    };
                    self.out.push(r.to_frame(self.node));
                }
                _ => {}
            }
        }
    }

    #[test]
    fn startup_enable_disable() {
        let map = BusMap::builtin();
        let config = map.master_config(false).unwrap();
        let drive_a = map.node(NodeRole::DriveA).unwrap().node_id().unwrap();
        let mut master = Master::new(config);
        let mut drive = BusDrive {
            node: drive_a,
            nmt: NmtState::PreOperational,
            inner: TestDrive::new(PowerState::SwitchOnDisabled),
            tpdo: master.tpdo_mapping(0x181).unwrap().clone(),
            rpdo: master.rpdo_mapping(0x201).unwrap().clone(),
            out: vec![],
            booted: false,
        };
        let mut link = DriveLink::from_busmap(&map, NodeRole::DriveA).unwrap();
        let cw_slot = link.controlword_slot().unwrap();
        assert_eq!((cw_slot.cob_id, cw_slot.position), (0x201, 2));
        let mut events = vec![];
        let mut started = false;
        let mut now = Duration::from_secs(100);
        master.start(now);

        for cycle_no in 0..200 {
            master.handle_timeout(now);
            // The drive's heartbeat every 5th cycle, boot-up first.
            if cycle_no % 5 == 0 {
                let state = if drive.booted {
                    drive.nmt
                } else {
                    NmtState::BootUp
                };
                drive.booted = true;
                drive.out.push(encode_heartbeat(drive_a, state));
            }
            // Exchange frames until the bus is quiet (SDO round trips take no cycle time).
            for _ in 0..50 {
                while let Some(f) = master.poll_transmit() {
                    drive.handle(&f);
                }
                for f in std::mem::take(&mut drive.out) {
                    master.handle_frame(&f, now).unwrap();
                }
                while let Some(e) = master.poll_event() {
                    let _ = link.handle_event(&e, now);
                    events.push(e);
                }
                link.pump(&mut master, now);
                if master.poll_timeout().is_some_and(|t| t > now) && drive.out.is_empty() {
                    break;
                }
            }
            if *link.startup_status() == StartupStatus::Done && !started {
                started = true;
                master.nmt(NmtCommand::Start, NmtTarget::All);
                link.client_mut().set_goal(Goal::Enabled, now);
            }
            let client = link.client_mut();
            if client.is_reached() && client.goal() == Goal::Enabled {
                client.set_goal(Goal::Disabled, now);
            }
            client.handle_timeout(now);
            // This cycle's RPDO: target position, target torque, controlword last.
            let cw = client.controlword();
            if drive.nmt == NmtState::Operational {
                master
                    .send_pdo(0x201, &[0.0, 0.0, f64::from(cw.bits())])
                    .unwrap();
            }
            if started && client.is_reached() && client.goal() == Goal::Disabled {
                break;
            }
            now += CYCLE;
        }
        assert_eq!(link.startup_status(), &StartupStatus::Done);
        assert_eq!(
            drive.inner.od[&ObjectAddress::new(0x6072, 0)],
            800u16.to_le_bytes()
        );
        assert_eq!(
            drive.inner.od[&ObjectAddress::new(0x1016, 1)],
            0x007F_012Cu32.to_le_bytes()
        );
        assert_eq!(drive.inner.state, PowerState::SwitchOnDisabled);
        let drive_events: Vec<_> = std::iter::from_fn(|| link.client_mut().poll_event()).collect();
        for e in [
            DriveEvent::ModeConfirmed(Mode::CyclicSyncPosition),
            DriveEvent::GoalReached(Goal::Enabled),
            DriveEvent::GoalReached(Goal::Disabled),
        ] {
            assert!(drive_events.contains(&e), "{e:?} not in {drive_events:?}");
        }
        assert!(
            events.contains(&MasterEvent::Heartbeat(HeartbeatEvent::BootUp {
                node: drive_a
            }))
        );
        assert!(
            events.contains(&MasterEvent::Heartbeat(HeartbeatEvent::Started {
                node: drive_a,
                state: NmtState::PreOperational
            }))
        );
        assert!(
            events.contains(&MasterEvent::Heartbeat(HeartbeatEvent::StateChanged {
                node: drive_a,
                from: NmtState::PreOperational,
                to: NmtState::Operational
            }))
        );
        // It went through Operation enabled on the way.
        assert!(drive.inner.controlwords.contains(&0x0F));
        assert!(
            !drive_events
                .iter()
                .any(|e| matches!(e, DriveEvent::Stuck { .. }))
        );
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, MasterEvent::SyncOverrun { .. }))
        );
    }
}

mod prop {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Any statusword sequence: no panic, halt never set unasked, and once the goal was
        /// lost no controlword resets a fault or enables operation until a new goal.
        #[test]
        fn drive_client_under_any_statuswords(
            words in proptest::collection::vec(any::<u16>(), 1..200),
            sdo_ok in proptest::collection::vec(any::<bool>(), 0..20),
        ) {
            let mut c = DriveClient::new(Mode::CyclicSyncTorque, DEFAULT_TRANSITION_TIMEOUT);
            let mut now = Duration::ZERO;
            c.set_goal(Goal::Enabled, now);
            let mut sdo = sdo_ok.into_iter();
            let mut lost = false;
            for w in words {
                c.handle_statusword(w, now);
                while let Some(op) = c.poll_sdo() {
                    let result = match (sdo.next().unwrap_or(true), &op) {
                        (false, _) => Err(SdoError::Timeout(Duration::ZERO)),
                        (true, SdoOp::Read { .. }) => Ok(SdoDone::Read(vec![10])),
                        (true, SdoOp::Write { .. }) => Ok(SdoDone::Written),
                    };
                    let ev = SdoEvent { id: TransferId(0), node: NodeId::new(1).unwrap(), object: op.object(), result };
                    let _ = c.handle_sdo(&ev, now);
                }
                c.handle_timeout(now);
                let cw = c.controlword();
                prop_assert!(!cw.contains(Controlword::HALT));
                while let Some(e) = c.poll_event() {
                    if matches!(e, DriveEvent::GoalLost { .. }) {
                        lost = true;
                    }
                }
                if lost {
                    prop_assert_eq!(cw.bits(), 0);
                }
                now += CYCLE;
            }
        }
    }
}

#[test]
fn drive_link_routes_by_transfer_and_restarts_after_reboot() {
    use crate::busmap::BusMap;
    use crate::canopen::heartbeat::HeartbeatEvent;
    use crate::canopen::{Master, MasterEvent};
    let map = BusMap::builtin();
    let mut master = Master::new(map.master_config(false).unwrap());
    let mut link = DriveLink::from_busmap(&map, NodeRole::DriveB).unwrap();
    assert_eq!(link.node().get(), 2);
    assert!(DriveLink::from_busmap(&map, NodeRole::Sensor).is_none());
    let now = Duration::ZERO;
    link.pump(&mut master, now);
    let first = master.poll_transmit().unwrap();
    assert_eq!(first.to_string(), "602#2B72600020030000");
    // An SDO event of another transfer on the same node is not the link's.
    let foreign = MasterEvent::Sdo(SdoEvent {
        id: TransferId(999),
        node: link.node(),
        object: ObjectAddress::new(0x6072, 0),
        result: Ok(SdoDone::Written),
    });
    assert!(!link.handle_event(&foreign, now));
    // Statusword by TPDO.
    let pdo = MasterEvent::Pdo {
        node: link.node(),
        cob_id: 0x182,
        values: crate::canopen::pdo::PdoValues::from_slice(&[f64::from(0x0250u16), 0.0, 0.0]),
    };
    assert!(link.handle_event(&pdo, now));
    assert_eq!(
        link.client().power_state(),
        Some(PowerState::SwitchOnDisabled)
    );
    // Reboot: the client forgets the state; the start-up begins again.
    let reboot = MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node: link.node() });
    assert!(link.handle_event(&reboot, now));
    assert_eq!(link.client().power_state(), None);
    assert_eq!(link.startup_status(), &StartupStatus::Running);
    link.pump(&mut master, now);
}

#[test]
fn node_startup_link_writes_and_reads_back_the_producer_heartbeat() {
    use crate::busmap::BusMap;
    use crate::canopen::heartbeat::HeartbeatEvent;
    use crate::canopen::sdo::AbortCode;
    use crate::canopen::{Master, MasterEvent};
    let map = BusMap::builtin();
    let mut master = Master::new(map.master_config(true).unwrap());
    let mut link = NodeStartupLink::from_busmap(&map, NodeRole::Sensor).unwrap();
    assert_eq!(link.node().get(), 3);
    let now = Duration::ZERO;
    link.pump(&mut master, now);
    // Expedited download of 2 bytes: 100 ms to 0x1017:0 of node 3.
    let write = master.poll_transmit().unwrap();
    assert_eq!(write.to_string(), "603#2B17100064000000");
    assert!(link.sdo_in_flight());
    link.pump(&mut master, now);
    assert!(master.poll_transmit().is_none(), "one access at a time");
    let node = link.node();
    let sdo = |id, result| {
        MasterEvent::Sdo(SdoEvent {
            id,
            node,
            object: ObjectAddress::new(0x1017, 0),
            result,
        })
    };
    // Only its own transfer counts.
    assert!(!link.handle_event(&sdo(TransferId(999), Ok(SdoDone::Written)), now));
    assert!(link.handle_event(&sdo(TransferId(0), Ok(SdoDone::Written)), now));
    link.pump(&mut master, now);
    // The read-back is submitted (the master sends it once its write is answered on the bus).
    assert!(link.sdo_in_flight());
    assert!(link.handle_event(&sdo(TransferId(1), Ok(SdoDone::Read(vec![100, 0]))), now));
    assert_eq!(link.startup_status(), &StartupStatus::Done);
    assert!(!link.sdo_in_flight());

    // A reboot starts it again; a refused write fails it, naming the step.
    let reboot = MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node: link.node() });
    assert!(link.handle_event(&reboot, now));
    assert_eq!(link.startup_status(), &StartupStatus::Running);
    link.pump(&mut master, now);
    let _ = master.poll_transmit();
    let abort = Err(SdoError::Aborted(AbortCode::DeviceState));
    assert!(link.handle_event(&sdo(TransferId(2), abort), now));
    match link.startup_status() {
        StartupStatus::Failed(e) => {
            assert!(e.to_string().starts_with("heartbeat producer (0x1017:0)"))
        }
        other => panic!("{other:?}"),
    }
    // The instrument's link exists; on hardware the controller leaves it out (simulation only).
    assert!(NodeStartupLink::from_busmap(&map, NodeRole::Instrument).is_some());
    let mut without = map.clone();
    without
        .nodes
        .retain(|n| n.name != NodeRole::Instrument.name());
    assert!(NodeStartupLink::from_busmap(&without, NodeRole::Instrument).is_none());
}

/// With an identity in the map, the start-up first reads 0x1018 (never writes it) and refuses
/// another node before anything is written, naming the difference; the right node starts.
#[test]
fn startup_checks_the_identity_first() {
    use crate::busmap::IdentitySection;
    let expected = IdentitySection {
        vendor_id: 0x0000_0195,
        product_code: 0x402,
        revision: None,
    };
    let steps = || {
        let mut v = identity_steps(&expected);
        v.extend(startup_steps(&startup_config()));
        v
    };
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    d.od.insert(
        ObjectAddress::new(0x1018, 1),
        0x195u32.to_le_bytes().to_vec(),
    );
    d.od.insert(
        ObjectAddress::new(0x1018, 2),
        0x402u32.to_le_bytes().to_vec(),
    );
    let mut s = Startup::new(steps());
    assert!(matches!(
        s.poll_sdo(),
        Some(SdoOp::Read {
            object: ObjectAddress {
                index: 0x1018,
                sub: 1
            }
        })
    ));
    // The identity is only read: a start-up whose every write is seen never writes 0x1018.
    let mut s2 = Startup::new(steps());
    let mut written = Vec::new();
    while let Some(op) = s2.poll_sdo() {
        if let SdoOp::Write { object, .. } = &op {
            written.push(*object);
        }
        let ev = d.sdo(op);
        assert!(s2.handle_sdo(&ev, Duration::ZERO));
    }
    assert_eq!(s2.status(), &StartupStatus::Done);
    assert!(!written.iter().any(|w| w.index == 0x1018), "{written:x?}");
    assert!(
        written.contains(&ObjectAddress::new(0x6072, 0)),
        "{written:x?}"
    );
    // Exactly the u32: two bytes 95 81 are 0x8195, not a sign-extended 0xFFFF8195.
    let odd = IdentitySection {
        vendor_id: 0xFFFF_8195,
        ..expected
    };
    let mut s3 = Startup::new(identity_steps(&odd));
    let mut short = TestDrive::new(PowerState::SwitchOnDisabled);
    short
        .od
        .insert(ObjectAddress::new(0x1018, 1), vec![0x95, 0x81]);
    run_startup(&mut s3, &mut short);
    assert!(
        matches!(
            s3.status(),
            StartupStatus::Failed(StartupError::Identity { .. })
        ),
        "{:?}",
        s3.status()
    );

    let mut other = TestDrive::new(PowerState::SwitchOnDisabled);
    other.od.insert(
        ObjectAddress::new(0x1018, 1),
        0x195u32.to_le_bytes().to_vec(),
    );
    other.od.insert(
        ObjectAddress::new(0x1018, 2),
        0x999u32.to_le_bytes().to_vec(),
    );
    let mut s = Startup::new(steps());
    run_startup(&mut s, &mut other);
    match s.status() {
        StartupStatus::Failed(e) => assert_eq!(
            e.to_string(),
            "product code (0x1018:2): the bus map expects 0x00000402, the node reports 0x00000999"
        ),
        st => panic!("{st:?}"),
    }
    assert!(
        !other.od.contains_key(&ObjectAddress::new(0x6072, 0)),
        "nothing written to another node"
    );
}

/// A commissioning record: the limits the start-up writes (not the mode), a TOML round trip,
/// the start-up checks read its values before anything is written and refuse a drive that holds
/// another, and a config that differs from the record is named.
#[test]
fn a_commissioning_record_is_checked_before_anything_is_written() {
    use super::commissioning::*;
    let mut config = startup_config();
    config.position_limits_inc = Some([-136_533, 0]);
    config.following_error_window_inc = Some(5_689);
    let steps = commissioning_steps(&config);
    assert!(
        steps.iter().all(|s| s.object.index != 0x6060),
        "the mode is not commissioned"
    );
    assert_eq!(steps.len(), 8, "{steps:?}");
    let node = NodeRecord {
        name: "drive_a".into(),
        id: 1,
        identity: Identity {
            vendor_id: 0x195,
            product_code: 0x402,
            revision: 0x1_0000,
            serial_number: 7,
        },
        value: steps
            .iter()
            .map(|s| StoredValue {
                what: s.what.into(),
                index: s.object.index,
                sub: s.object.sub,
                value: le_signed(&s.value),
            })
            .collect(),
    };
    let record = CommissioningRecord {
        commissioned_at: "2026-12-22T08:00:00.000Z".into(),
        busmap: "machine.toml".into(),
        node: vec![node],
    };
    let dir = std::env::temp_dir().join(format!("tbm-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = CommissioningRecord::path_beside(&dir.join("machine.toml"));
    assert_eq!(path.file_name().unwrap(), "machine.commissioning.toml");
    std::fs::write(&path, record.to_toml()).unwrap();
    let back = CommissioningRecord::load(&path).unwrap();
    assert_eq!(back, record);
    let node = back.check_config("drive_a", 1, &config).unwrap();
    let checks = node.checks();
    assert!(checks.iter().all(|s| s.kind == StepKind::Stored));
    assert_eq!(checks.len(), 4 + 8);

    // A drive that holds the record's values passes; one restored to 1000 per mille does not.
    let mut d = TestDrive::new(PowerState::SwitchOnDisabled);
    for c in &checks {
        d.od.insert(c.object, c.value.clone());
    }
    let mut s = Startup::new(checks.clone());
    run_startup(&mut s, &mut d);
    assert_eq!(s.status(), &StartupStatus::Done);
    d.od.insert(
        ObjectAddress::new(0x6072, 0),
        1000u16.to_le_bytes().to_vec(),
    );
    let before = d.od.clone();
    let mut s = Startup::new(checks);
    run_startup(&mut s, &mut d);
    let StartupStatus::Failed(e) = s.status() else {
        panic!("{:?}", s.status())
    };
    assert_eq!(
        e.to_string(),
        "max torque (0x6072:0): the commissioning record says 800, the drive holds 1000: \
         commission it again (tbm commission) or bring back the drive that was commissioned"
    );
    assert_eq!(d.od, before, "the checks write nothing");

    // The map changed since: named before the bus is touched.
    config.max_torque_permille = 700;
    let e = back.check_config("drive_a", 1, &config).unwrap_err();
    assert!(
        e.to_string()
            .contains("the commissioning record says 800, the bus map and limits now give 700"),
        "{e}"
    );
    assert!(matches!(
        back.check_config("drive_b", 2, &config),
        Err(RecordError::Missing { .. })
    ));
    assert!(matches!(
        back.check_config("drive_a", 5, &config),
        Err(RecordError::OtherId {
            map_id: 5,
            recorded_id: 1,
            ..
        })
    ));
    // A value the record lacks is named as missing, not as a recorded 0.
    let mut short = back.clone();
    short.node[0].value.retain(|v| v.index != 0x6065);
    config.max_torque_permille = 800;
    let e = short.check_config("drive_a", 1, &config).unwrap_err();
    assert!(
        matches!(
            e,
            RecordError::NotRecorded {
                object: ObjectAddress { index: 0x6065, .. },
                ..
            }
        ),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
