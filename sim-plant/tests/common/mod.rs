//! A scripted master in lock-step with the emulated machine, in one thread: firmware-bridge's
//! CANopen [`Master`] and one [`DriveLink`] per drive on one side, [`SimMachine`] on the other,
//! frames handed across directly (every frame of both directions recorded in order). Time is
//! `cycles x 20 ms`; nothing sleeps or reads a clock.
#![allow(dead_code)]

use std::time::Duration;

use firmware_bridge::busmap::{BusMap, NodeRole};
use firmware_bridge::canopen::emcy::Emergency;
use firmware_bridge::canopen::nmt::{NmtCommand, NmtTarget};
use firmware_bridge::canopen::sdo::{SdoDone, SdoError, SdoOp};
use firmware_bridge::canopen::{Master, MasterEvent, NodeId, ObjectAddress};
use firmware_bridge::cia402::{DriveLink, Goal, PowerState, StartupStatus};
use firmware_bridge::frame::CanFrame;
use sim_plant::faults::parse_spec;
use sim_plant::nodes::{MachineConfig, SimMachine};
use sim_plant::physics::PlantParams;

/// Master and machine in lock-step.
pub struct Bench {
    /// The plant.
    pub machine: SimMachine,
    /// The master.
    pub master: Master,
    /// Drive A and B as the master sees them.
    pub links: Vec<DriveLink>,
    /// Plant and master time.
    pub now: Duration,
    /// SYNC period.
    pub period: Duration,
    /// Every frame in order, `M>` master to plant, `P>` plant to master.
    pub log: Vec<String>,
    /// Frames the plant sent, with the plant's SYNC count when they were sent.
    pub plant_frames: Vec<(u64, CanFrame)>,
    /// Master events not consumed by a drive link.
    pub events: Vec<(Duration, MasterEvent)>,
    /// Drop the master's heartbeat frames (a master whose heartbeat stops).
    pub drop_master_heartbeat: bool,
    /// Drive A's position target, deg; drive B's.
    pub target_deg: [Option<f64>; 2],
    /// Send RPDOs each cycle.
    pub send_rpdos: bool,
    /// The plant's SYNC count after the last cycle (the next SYNC is `cycle + 1`).
    pub cycle: u64,
}

impl Bench {
    /// The default machine and a master from the built-in bus map, both booted.
    pub fn new() -> Self {
        Self::with_config(MachineConfig::new(PlantParams::default()))
    }

    /// A bench around this machine.
    pub fn with_config(config: MachineConfig) -> Self {
        let map = BusMap::builtin();
        let machine = SimMachine::new(config).expect("machine");
        let master = Master::new(map.master_config(true).expect("master config"));
        let links = NodeRole::DRIVES
            .into_iter()
            .map(|role| DriveLink::from_busmap(&map, role).expect("drive link"))
            .collect();
        let period = machine.sync_period();
        let mut b = Self {
            machine,
            master,
            links,
            now: Duration::ZERO,
            period,
            log: vec![],
            plant_frames: vec![],
            events: vec![],
            drop_master_heartbeat: false,
            target_deg: [None; 2],
            send_rpdos: true,
            cycle: 0,
        };
        b.master.start(b.now);
        b.machine.boot(b.now);
        b.exchange();
        b
    }

    /// Hand frames across until both sides are quiet.
    pub fn exchange(&mut self) {
        loop {
            let mut moved = false;
            while let Some(f) = self.master.poll_transmit() {
                moved = true;
                if self.drop_master_heartbeat && f.std_id() == Some(0x77F) {
                    continue;
                }
                self.log.push(format!("M> {f}"));
                self.machine.handle_frame(&f, self.now);
            }
            while let Some(f) = self.machine.poll_transmit() {
                moved = true;
                self.log.push(format!("P> {f}"));
                self.plant_frames.push((self.machine.cycle(), f));
                let _ = self.master.handle_frame(&f, self.now);
            }
            while let Some(e) = self.master.poll_event() {
                moved = true;
                let mut mine = false;
                for l in &mut self.links {
                    mine |= l.handle_event(&e, self.now);
                }
                if !mine || matches!(e, MasterEvent::Pdo { .. }) {
                    self.events.push((self.now, e));
                }
            }
            for l in &mut self.links {
                l.pump(&mut self.master, self.now);
            }
            if !moved {
                break;
            }
        }
    }

    /// The last value of a TPDO signal the master decoded (e.g. drive A's position, deg).
    pub fn signal(&self, name: &str) -> Option<f64> {
        let map = BusMap::builtin();
        let r = map.signal(name)?;
        self.events.iter().rev().find_map(|(_, e)| match e {
            MasterEvent::Pdo { cob_id, values, .. } if *cob_id == r.cob_id => {
                values.get(r.position).copied()
            }
            _ => None,
        })
    }

    /// One 20 ms cycle: SYNC (and heartbeat) out, TPDOs in, RPDOs out, one physics period.
    pub fn cycle(&mut self) {
        self.master.handle_timeout(self.now);
        self.exchange();
        if self.send_rpdos {
            self.send_rpdo();
        }
        self.exchange();
        self.cycle = self.machine.cycle();
        self.now += self.period;
        self.machine.advance(self.period, self.now);
        self.machine.handle_timeout(self.now);
        self.exchange();
    }

    /// Run `n` cycles.
    pub fn cycles(&mut self, n: u64) {
        for _ in 0..n {
            self.cycle();
        }
    }

    /// Run cycles until `done` or `limit` cycles; how many ran.
    pub fn until(&mut self, limit: u64, mut done: impl FnMut(&Self) -> bool) -> Option<u64> {
        for k in 0..limit {
            if done(self) {
                return Some(k);
            }
            self.cycle();
        }
        done(self).then_some(limit)
    }

    fn send_rpdo(&mut self) {
        for (k, name) in NodeRole::DRIVES.map(NodeRole::name).iter().enumerate() {
            if self.master.node_state(self.links[k].node())
                != Some(firmware_bridge::canopen::nmt::NmtState::Operational)
            {
                continue;
            }
            let pos = self.target_deg[k]
                .or_else(|| self.signal(&format!("{name}_position_deg")))
                .unwrap_or(0.0);
            let cw = self.links[k].client_mut().controlword();
            let cob = self.links[k].controlword_slot().map_or(0, |s| s.cob_id);
            let _ = self.master.send_pdo(cob, &[pos, 0.0, f64::from(cw.bits())]);
        }
    }

    /// Wait for both start-ups, then NMT start all.
    pub fn start_up(&mut self) {
        let done = self.until(100, |b| {
            b.links
                .iter()
                .all(|l| *l.startup_status() == StartupStatus::Done)
        });
        assert!(
            done.is_some(),
            "start-up: {:?}",
            self.links
                .iter()
                .map(|l| l.startup_status().clone())
                .collect::<Vec<_>>()
        );
        self.master.nmt(NmtCommand::Start, NmtTarget::All);
        self.exchange();
        self.cycles(2);
    }

    /// Start up and enable both drives; cycles it took.
    pub fn enable(&mut self) -> u64 {
        self.start_up();
        let now = self.now;
        for l in &mut self.links {
            l.client_mut().set_goal(Goal::Enabled, now);
        }
        self.until(100, |b| b.links.iter().all(|l| l.client().is_reached()))
            .expect("both drives reach Operation enabled")
    }

    /// The drive's power state in the plant.
    pub fn state(&self, k: usize) -> PowerState {
        match k {
            0 => self.machine.drive_a().app().state(),
            _ => self.machine.drive_b().app().state(),
        }
    }

    /// An SDO transfer to `node`, run to completion (a few exchanges, no cycles needed).
    pub fn sdo(&mut self, node: u8, op: SdoOp) -> Result<SdoDone, SdoError> {
        let node = NodeId::new(node).expect("node id");
        let id = self.master.sdo(node, op, self.now);
        self.exchange();
        let i = self
            .events
            .iter()
            .position(|(_, e)| matches!(e, MasterEvent::Sdo(s) if s.id == id))
            .expect("SDO answered in the same instant");
        match self.events.remove(i).1 {
            MasterEvent::Sdo(s) => s.result,
            _ => unreachable!(),
        }
    }

    /// Read an object as little-endian bytes.
    pub fn read(&mut self, node: u8, index: u16, sub: u8) -> Result<Vec<u8>, SdoError> {
        let object = ObjectAddress::new(index, sub);
        match self.sdo(node, SdoOp::Read { object })? {
            SdoDone::Read(d) => Ok(d),
            SdoDone::Written => Ok(vec![]),
        }
    }

    /// Write bytes to an object.
    pub fn write(&mut self, node: u8, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoError> {
        self.sdo(
            node,
            SdoOp::Write {
                object: ObjectAddress::new(index, sub),
                data: data.to_vec(),
            },
        )
        .map(|_| ())
    }

    /// Emergencies received, with the time and node.
    pub fn emergencies(&self) -> Vec<(Duration, u8, Emergency)> {
        self.events
            .iter()
            .filter_map(|(t, e)| match e {
                MasterEvent::Emergency { node, emergency } => Some((*t, node.get(), *emergency)),
                _ => None,
            })
            .collect()
    }

    /// Inject a fault by its command-line spec.
    pub fn inject(&mut self, spec: &str) {
        let f = parse_spec(spec).expect("fault spec");
        self.machine.inject(f).expect("fault accepted");
    }

    /// Plant frames sent in cycles `from..to` with this COB-ID.
    pub fn frames_with_id(&self, id: u16, from: u64, to: u64) -> Vec<CanFrame> {
        self.plant_frames
            .iter()
            .filter(|(c, f)| (from..to).contains(c) && f.std_id() == Some(id))
            .map(|(_, f)| *f)
            .collect()
    }
}
