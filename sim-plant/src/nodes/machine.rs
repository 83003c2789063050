//! [`SimMachine`]: the machine's emulated nodes coupled to the physics, with the fault effects.
//!
//! Sans-IO like its nodes: frames go in with [`SimMachine::handle_frame`] (which says whether it
//! was a SYNC), time goes in with [`SimMachine::advance`] (one physics step) and
//! [`SimMachine::handle_timeout`] (heartbeats), frames come out of
//! [`SimMachine::poll_transmit`]. The runner decides when: in lock-step one `advance` of one
//! SYNC period per SYNC; in real time one per wall-clock tick.
//!
//! On a SYNC every node first applies its RPDOs and samples its TPDOs from the state the last
//! physics step left (a drive's statusword therefore answers last cycle's controlword).

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use firmware_bridge::busmap::{BusMap, Direction, NodeKind, NodeRole};
use firmware_bridge::canopen::NodeId;
use firmware_bridge::canopen::node_id::COB_SYNC;
use firmware_bridge::frame::{CanFrame, FrameKind, ext_id, std_id};

use super::drive::{DriveApp, DriveConfig};
use super::instrument::{InstrumentApp, InstrumentValues};
use super::node::{CanopenNode, NodeError, StoredParameter};
use super::prng::Rng;
use super::sensor::{SensorApp, SensorModel};
use crate::faults::{Fault, FaultChange, FaultEngine, FaultError, MAX_FRAMES, ScheduledFault};
use crate::physics::{
    DriveCommand, DriveCommands, DriveMode, Hand, MuscleSet, ParamsError, Plant, PlantOutputs,
    PlantParams, validation::SETTLE_S,
};

/// The emulated drives' internal control cycle, s. **CHOICE**: servo drives close their current
/// loop at 8-16 kHz and run their velocity/position loops, profile generator and power state
/// machine at 1-4 kHz; 1 ms is the slow end. The drive reacts (a quick stop ramp, its end at
/// standstill) within one such cycle, not once per SYNC.
pub const DRIVE_CYCLE_S: f64 = 1e-3;

/// The rehearsal's submaximal contraction of the back muscles (`effort submaximal`), stimulation
/// u. **CHOICE**: sect. 2.2 asks for a submaximal contraction against the fixed machine and
/// gives no level; 0.2 pushes the held table at neutral with about 21 N m on the default
/// subject, below the stimulation's saturation (about 26 N m from 0.3 up) and far below 80 N m.
pub const SUBMAXIMAL_EFFORT_U: f64 = 0.2;

/// Everything the machine is built from.
#[derive(Debug, Clone)]
pub struct MachineConfig {
    /// The bus map (node ids, PDOs, SYNC period).
    pub busmap: BusMap,
    /// The physics' parameters (the virtual subject).
    pub params: PlantParams,
    /// Seed of the sensor noise and of garbage frames.
    pub seed: u64,
    /// The sensor node's measurement model.
    pub sensor: SensorModel,
    /// Emulate the simulation-only instrument node.
    pub instrument: bool,
    /// Faults scheduled from the start.
    pub faults: Vec<ScheduledFault>,
    /// How long the subject lies on the machine before it is switched on, s: the physics
    /// settles from the model's initial condition with the table free and joint B held
    /// ([`Plant::settle`]), so the first trial does not start in that transient. 0: none.
    pub presettle_s: f64,
}

impl MachineConfig {
    /// The built-in bus map, the default subject, seed 1, the instrument on, no faults, the
    /// paper's 2 s of settling ([`SETTLE_S`]).
    pub fn new(params: PlantParams) -> Self {
        Self {
            busmap: BusMap::builtin(),
            params,
            seed: 1,
            sensor: SensorModel::default(),
            instrument: true,
            faults: vec![],
            presettle_s: SETTLE_S,
        }
    }
}

/// Why the machine could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MachineError {
    /// The physics refused its parameters.
    #[error("physics: {0}")]
    Physics(#[from] ParamsError),
    /// A node of the bus map could not be emulated.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The bus map lacks a node the machine needs.
    #[error("bus map: {0}")]
    BusMap(String),
    /// A scheduled fault names nothing.
    #[error(transparent)]
    Fault(#[from] FaultError),
    /// The settling time before power-on is not a time.
    #[error("settling time {0} s is not within 0..={MAX_PRESETTLE_S} s")]
    Presettle(f64),
    /// A voluntary stimulation outside 0..=1.
    #[error("effort u = {0} is not a stimulation within 0..=1")]
    Effort(f64),
}

/// The longest settling before power-on, s (ten minutes on the table).
pub const MAX_PRESETTLE_S: f64 = 600.0;

/// Which emulated node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NodeRef {
    /// Drive A.
    DriveA,
    /// Drive B.
    DriveB,
    /// The sensor node.
    Sensor,
    /// The instrument node.
    Instrument,
}

#[derive(Debug, Clone, Default)]
struct Effects {
    silenced: BTreeSet<NodeRef>,
    stale: BTreeMap<u16, u32>,
    delay: BTreeMap<NodeRef, u32>,
    babble: Vec<(u16, u32)>,
    lag_ms: Vec<u32>,
    spike_nm: [Option<f64>; 2],
    spastic: Option<Spasticity>,
}

/// A spastic subject's stimulation ramp (the `spastic` fault).
#[derive(Debug, Clone, Copy)]
struct Spasticity {
    from: f64,
    per_s: f64,
    max: f64,
    since_s: f64,
    muscles: MuscleSet,
}

impl Spasticity {
    /// The stimulation at plant time `t_s`: from `from`, rising at `per_s`, held at `max`.
    fn stimulation_at(&self, t_s: f64) -> f64 {
        (self.from + self.per_s * (t_s - self.since_s).max(0.0))
            .min(self.max)
            .clamp(0.0, 1.0)
    }
}

/// The emulated machine: drive A, drive B, the sensor node, the instrument, and the physics.
pub struct SimMachine {
    plant: Plant,
    drive_a: CanopenNode<DriveApp>,
    drive_b: CanopenNode<DriveApp>,
    sensor: CanopenNode<SensorApp>,
    instrument: Option<CanopenNode<InstrumentApp>>,
    tpdo_cobs: BTreeMap<NodeRef, Vec<u16>>,
    names: BTreeMap<String, NodeRef>,
    faults: FaultEngine,
    effects: Effects,
    delayed: VecDeque<(u64, CanFrame)>,
    tx: VecDeque<CanFrame>,
    cycle: u64,
    rng: Rng,
    sync_period: Duration,
    peak_torque_nm: [f64; 2],
    outputs: PlantOutputs,
    /// The subject's voluntary stimulation of the back muscles (rest: the paper's u).
    effort_u: f64,
}

impl std::fmt::Debug for SimMachine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimMachine")
            .field("cycle", &self.cycle)
            .field(NodeRole::DriveA.name(), &self.drive_a.app().state())
            .field(NodeRole::DriveB.name(), &self.drive_b.app().state())
            .finish_non_exhaustive()
    }
}

impl SimMachine {
    /// Build the machine from the bus map's drive, sensor and instrument nodes.
    pub fn new(config: MachineConfig) -> Result<Self, MachineError> {
        let map = &config.busmap;
        let find = |kind: NodeKind, k: usize| {
            map.nodes
                .iter()
                .filter(|n| n.kind == kind)
                .nth(k)
                .ok_or_else(|| MachineError::BusMap(format!("no {kind:?} node #{k}")))
        };
        let (sa, sb) = (find(NodeKind::Drive, 0)?, find(NodeKind::Drive, 1)?);
        let ss = find(NodeKind::Sensor, 0)?;
        let peak = [
            config.params.drive_a.peak_torque_nm,
            config.params.drive_b.peak_torque_nm,
        ];
        let drive_a = CanopenNode::new(
            sa,
            DriveApp::new(NodeRole::DriveA.name(), drive_config(sa, peak[0])),
        )?;
        let drive_b = CanopenNode::new(
            sb,
            DriveApp::new(NodeRole::DriveB.name(), drive_config(sb, peak[1])),
        )?;
        let window_s = f64::from(map.master.sync_period_ms.max(1)) * 1e-3;
        let sensor = CanopenNode::new(
            ss,
            SensorApp::new(config.sensor, config.seed).with_window_s(window_s),
        )?;
        let instrument = match (config.instrument, find(NodeKind::Instrument, 0)) {
            (true, Ok(si)) => Some(CanopenNode::new(si, InstrumentApp::new())?),
            _ => None,
        };
        let mut names = BTreeMap::new();
        let mut tpdo_cobs = BTreeMap::new();
        for (r, section) in [
            (NodeRef::DriveA, Some(sa)),
            (NodeRef::DriveB, Some(sb)),
            (NodeRef::Sensor, Some(ss)),
            (
                NodeRef::Instrument,
                instrument.as_ref().and(find(NodeKind::Instrument, 0).ok()),
            ),
        ] {
            let Some(s) = section else { continue };
            names.insert(s.name.clone(), r);
            let id = s
                .node_id()
                .ok_or_else(|| MachineError::BusMap(s.name.clone()))?;
            let cobs = s
                .tpdo
                .iter()
                .filter_map(|p| p.resolved_cob_id(id, Direction::Tpdo))
                .collect();
            tpdo_cobs.insert(r, cobs);
        }
        let sync_period = Duration::from_millis(u64::from(map.master.sync_period_ms.max(1)));
        if !(0.0..=MAX_PRESETTLE_S).contains(&config.presettle_s) {
            return Err(MachineError::Presettle(config.presettle_s));
        }
        let mut plant = Plant::new(config.params.clone())?;
        if config.presettle_s > 0.0 {
            plant.settle(config.presettle_s);
        }
        let outputs = *plant.outputs();
        let effort_u = plant.params().muscles.stimulation;
        let mut m = Self {
            plant,
            drive_a,
            drive_b,
            sensor,
            instrument,
            tpdo_cobs,
            names,
            faults: FaultEngine::new(),
            effects: Effects::default(),
            delayed: VecDeque::new(),
            tx: VecDeque::new(),
            cycle: 0,
            rng: Rng::new(config.seed ^ 0x6761_7262_6167_6521),
            sync_period,
            peak_torque_nm: peak,
            outputs,
            effort_u,
        };
        for f in config.faults {
            m.inject(f)?;
        }
        let at_rest = sensed(&m.outputs);
        m.sensor
            .with_app(Duration::ZERO, |app, _| app.set_truth(at_rest));
        m.share_outputs(Duration::ZERO);
        Ok(m)
    }

    /// The SYNC period of the bus map: what one lock-step advance covers.
    pub fn sync_period(&self) -> Duration {
        self.sync_period
    }

    /// How much later in wall time than it could the plant answers a SYNC (the `lag` fault;
    /// for the runner, which alone knows the wall clock).
    pub fn answer_lag(&self) -> Duration {
        let ms = self.effects.lag_ms.iter().copied().max().unwrap_or(0);
        Duration::from_millis(u64::from(ms))
    }

    /// Put the investigator's hands on the mobile table, or take them off (rehearsing neutral
    /// and ROM capture in idle mode, sect. 2.2).
    pub fn set_hand(&mut self, hand: Hand) {
        self.plant.set_hand(hand);
    }

    /// The investigator's hands as set.
    pub fn hand(&self) -> Hand {
        self.plant.hand()
    }

    /// The subject's voluntary contraction of the back (dorsal) muscles, stimulation `u` in
    /// 0..=1: the submaximal contraction against the fixed machine of sect. 2.2 (the resting u
    /// of sect. 2.5.5 relaxes it). The Hatze activation turns it into force within ~0.1 s. A
    /// `spastic` fault, while active, sets the stimulation instead.
    pub fn set_effort(&mut self, u: f64) -> Result<(), MachineError> {
        if !(u.is_finite() && (0.0..=1.0).contains(&u)) {
            return Err(MachineError::Effort(u));
        }
        self.effort_u = u;
        if self.effects.spastic.is_none() {
            self.plant.set_stimulation(MuscleSet::Dorsal, u);
        }
        Ok(())
    }

    /// The physics' parameters.
    pub fn plant_params(&self) -> &PlantParams {
        self.plant.params()
    }

    /// The subject's voluntary stimulation of the back muscles.
    pub fn effort(&self) -> f64 {
        self.effort_u
    }

    /// SYNCs received so far.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The physics' outputs after the last step.
    pub fn outputs(&self) -> &PlantOutputs {
        &self.outputs
    }

    /// Drive A.
    pub fn drive_a(&self) -> &CanopenNode<DriveApp> {
        &self.drive_a
    }

    /// Drive B.
    pub fn drive_b(&self) -> &CanopenNode<DriveApp> {
        &self.drive_b
    }

    /// The sensor node.
    pub fn sensor(&self) -> &CanopenNode<SensorApp> {
        &self.sensor
    }

    /// The instrument node, if emulated.
    pub fn instrument(&self) -> Option<&CanopenNode<InstrumentApp>> {
        self.instrument.as_ref()
    }

    /// Active faults.
    pub fn active_faults(&self) -> Vec<Fault> {
        self.faults.active().cloned().collect()
    }

    /// Pending faults.
    pub fn pending_faults(&self) -> Vec<ScheduledFault> {
        self.faults.pending().cloned().collect()
    }

    fn node_ref(&self, kind: &'static str, name: &str) -> Result<NodeRef, FaultError> {
        self.names.get(name).copied().ok_or(FaultError::Invalid {
            kind,
            why: format!(
                "no emulated node {name:?} (nodes: {})",
                self.names.keys().cloned().collect::<Vec<_>>().join(", ")
            ),
        })
    }

    /// Schedule a fault (checked against the bus map); it starts at its cycle, or at the next
    /// SYNC when that has passed.
    pub fn inject(&mut self, fault: ScheduledFault) -> Result<(), FaultError> {
        let kind = fault.fault.kind();
        match &fault.fault {
            Fault::Silence { node } | Fault::DelayPdo { node, .. } | Fault::Reboot { node } => {
                self.node_ref(kind, node)?;
            }
            Fault::DriveFault { node, .. } => {
                let r = self.node_ref(kind, node)?;
                if !matches!(r, NodeRef::DriveA | NodeRef::DriveB) {
                    return Err(FaultError::Invalid {
                        kind,
                        why: format!("{node} is not a drive"),
                    });
                }
            }
            Fault::Stale { node, tpdo } => {
                let r = self.node_ref(kind, node)?;
                let n = self.tpdo_cobs.get(&r).map_or(0, Vec::len);
                if !(1..=n).contains(&usize::from(*tpdo)) {
                    return Err(FaultError::Invalid {
                        kind,
                        why: format!("{node} has TPDOs 1..={n}"),
                    });
                }
            }
            Fault::Spastic {
                from, per_s, max, ..
            } if !((0.0..=1.0).contains(from)
                && (0.0..=1.0).contains(max)
                && per_s.is_finite()
                && *per_s >= 0.0) =>
            {
                return Err(FaultError::Invalid {
                    kind,
                    why: "stimulation must be in 0..=1 and rise (per_s >= 0)".into(),
                });
            }
            Fault::Garbage { count: n }
            | Fault::Unknown { count: n }
            | Fault::Babble { per_cycle: n, .. }
                if *n > MAX_FRAMES =>
            {
                return Err(FaultError::Invalid {
                    kind,
                    why: format!("{n} frames is over the limit of {MAX_FRAMES}"),
                });
            }
            _ => {}
        }
        tracing::info!(fault = %fault, "fault scheduled");
        self.faults.add(fault);
        Ok(())
    }

    /// End every fault and drop the pending ones.
    pub fn clear_faults(&mut self, now: Duration) {
        for c in self.faults.clear() {
            self.end_fault(&c, now);
        }
    }

    /// Power on every node at `now`: boot-up messages, Pre-operational, drives in Switch on
    /// disabled.
    pub fn boot(&mut self, now: Duration) {
        for d in [&mut self.drive_a, &mut self.drive_b] {
            d.with_app(now, |app, _| app.power_on());
            d.restore_application(now);
            d.boot(now);
        }
        self.sensor.restore_application(now);
        self.sensor.boot(now);
        if let Some(i) = &mut self.instrument {
            i.restore_application(now);
            i.boot(now);
        }
        self.run_faults(now);
        self.collect();
    }

    /// Give the node `name` what its memory held (a plant restarted with its store), before
    /// [`Self::boot`]; false when there is no such node.
    pub fn set_stored(&mut self, name: &str, stored: Vec<StoredParameter>) -> bool {
        match self.names.get(name) {
            Some(NodeRef::DriveA) => self.drive_a.set_stored(stored),
            Some(NodeRef::DriveB) => self.drive_b.set_stored(stored),
            Some(NodeRef::Sensor) => self.sensor.set_stored(stored),
            Some(NodeRef::Instrument) => match &mut self.instrument {
                Some(i) => i.set_stored(stored),
                None => return false,
            },
            None => return false,
        }
        true
    }

    /// The nodes whose store changed (0x1010 save, 0x1011 restore) since the last call, by bus
    /// map name, with what each holds now.
    pub fn take_store_changes(&mut self) -> Vec<(String, Vec<StoredParameter>)> {
        let mut out = Vec::new();
        let mut take = |name: &str, changed: bool, stored: &[StoredParameter]| {
            if changed {
                out.push((name.to_string(), stored.to_vec()));
            }
        };
        let c = self.drive_a.take_store_change();
        take(self.drive_a.name(), c, self.drive_a.stored());
        let c = self.drive_b.take_store_change();
        take(self.drive_b.name(), c, self.drive_b.stored());
        let c = self.sensor.take_store_change();
        take(self.sensor.name(), c, self.sensor.stored());
        if let Some(i) = &mut self.instrument {
            let c = i.take_store_change();
            take(i.name(), c, i.stored());
        }
        out
    }

    /// Feed a frame seen on the bus at `now`; returns whether it was a SYNC (the lock-step
    /// runner then advances one period). Never panics.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) -> bool {
        let sync = frame.kind() == FrameKind::Data && frame.std_id() == Some(COB_SYNC);
        if sync {
            self.cycle += 1;
            self.run_faults(now);
            self.release_delayed();
        }
        self.drive_a.handle_frame(frame, now);
        self.drive_b.handle_frame(frame, now);
        self.sensor.handle_frame(frame, now);
        if let Some(i) = &mut self.instrument {
            i.handle_frame(frame, now);
        }
        self.collect();
        if sync {
            self.babble();
        }
        sync
    }

    /// Advance the physics by `period` ending at `now`, in ticks of the drives' own control
    /// cycle ([`DRIVE_CYCLE_S`]): per tick the drives' commands, one physics step, the actual
    /// values back into the drives (which may finish a quick stop or fault reaction within the
    /// period, as a real drive does); the sensor node integrates each tick into its conversion (a
    /// sample at the next SYNC is the period's mean), the instrument takes the last state.
    pub fn advance(&mut self, period: Duration, now: Duration) {
        let dt = period.as_secs_f64();
        if dt <= 0.0 {
            return;
        }
        let ticks = (dt / DRIVE_CYCLE_S).ceil().max(1.0) as u32;
        let h = dt / f64::from(ticks);
        let start = now.saturating_sub(period);
        let mut sum = [0.0; 5];
        for i in 1..=ticks {
            let t = start + period.mul_f64(f64::from(i) / f64::from(ticks));
            self.tick(h, t);
            for (s, v) in sum.iter_mut().zip(sensed(&self.outputs)) {
                *s += v;
            }
        }
        let mean = sum.map(|s| s / f64::from(ticks));
        self.sensor.with_app(now, |app, _| app.integrate(mean, dt));
        self.share_outputs(now);
        self.collect();
    }

    /// One drive control cycle of `h` seconds ending at `t`.
    fn tick(&mut self, h: f64, t: Duration) {
        let mut cmd = [DriveCommand::FREE; 2];
        for (k, d) in [&mut self.drive_a, &mut self.drive_b]
            .into_iter()
            .enumerate()
        {
            cmd[k] = d.with_app(t, |app, ctx| app.command(h, ctx));
            if let Some(nm) = self.effects.spike_nm[k] {
                let peak = self.peak_torque_nm[k];
                cmd[k] = DriveCommand {
                    mode: DriveMode::Torque {
                        torque_nm: nm.clamp(-peak, peak),
                    },
                    max_torque_nm: peak,
                };
            }
        }
        if let Some(s) = &self.effects.spastic {
            let u = s.stimulation_at(t.as_secs_f64());
            self.plant.set_stimulation(s.muscles, u);
        }
        let commands = DriveCommands {
            a: cmd[0],
            b: cmd[1],
        };
        self.outputs = *self.plant.step(&commands, h);
        let o = self.outputs;
        self.drive_a.with_app(t, |app, ctx| {
            app.update(
                o.angle_a_deg,
                o.velocity_a_deg_s,
                o.motor_torque_a_nm,
                h,
                ctx,
            )
        });
        self.drive_b.with_app(t, |app, ctx| {
            app.update(
                o.angle_b_deg,
                o.velocity_b_deg_s,
                o.motor_torque_b_nm,
                h,
                ctx,
            )
        });
    }

    /// The instrument's values at `now` (the model's own state, not filtered; the sensor node
    /// integrates over the period in [`advance`](Self::advance)).
    fn share_outputs(&mut self, now: Duration) {
        let o = self.outputs;
        if let Some(i) = &mut self.instrument {
            i.with_app(now, |app, _| {
                app.set_values(InstrumentValues {
                    lumbar_deg: o.lumbar_angle_deg,
                    l45_compression_n: o.l45_ivd_compression_n,
                    l45_shear_n: o.l45_ivd_shear_n,
                    l45_moment_nm: o.l45_torque_nm,
                })
            });
        }
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due next.
    pub fn poll_timeout(&self) -> Option<Duration> {
        [
            self.drive_a.poll_timeout(),
            self.drive_b.poll_timeout(),
            self.sensor.poll_timeout(),
            self.instrument.as_ref().and_then(CanopenNode::poll_timeout),
        ]
        .into_iter()
        .flatten()
        .min()
    }

    /// Run what is due at `now`: heartbeats, the drives' heartbeat consumers.
    pub fn handle_timeout(&mut self, now: Duration) {
        self.drive_a.handle_timeout(now);
        self.drive_b.handle_timeout(now);
        self.sensor.handle_timeout(now);
        if let Some(i) = &mut self.instrument {
            i.handle_timeout(now);
        }
        self.collect();
    }

    /// The next frame to send.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        self.tx.pop_front()
    }

    fn collect(&mut self) {
        let mut out: Vec<(NodeRef, CanFrame)> = vec![];
        while let Some(f) = self.drive_a.poll_transmit() {
            out.push((NodeRef::DriveA, f));
        }
        while let Some(f) = self.drive_b.poll_transmit() {
            out.push((NodeRef::DriveB, f));
        }
        while let Some(f) = self.sensor.poll_transmit() {
            out.push((NodeRef::Sensor, f));
        }
        if let Some(i) = &mut self.instrument {
            while let Some(f) = i.poll_transmit() {
                out.push((NodeRef::Instrument, f));
            }
        }
        for (node, f) in out {
            if self.effects.silenced.contains(&node) {
                continue;
            }
            let cob = f.std_id().unwrap_or(0);
            if self.effects.stale.contains_key(&cob) {
                continue;
            }
            let is_tpdo = self.tpdo_cobs.get(&node).is_some_and(|c| c.contains(&cob));
            match self.effects.delay.get(&node) {
                Some(&d) if is_tpdo && d > 0 => {
                    self.delayed.push_back((self.cycle + u64::from(d), f));
                }
                _ => self.tx.push_back(f),
            }
        }
    }

    fn release_delayed(&mut self) {
        while let Some((due, _)) = self.delayed.front() {
            if *due > self.cycle {
                break;
            }
            if let Some((_, f)) = self.delayed.pop_front() {
                self.tx.push_back(f);
            }
        }
    }

    fn babble(&mut self) {
        for &(cob, n) in &self.effects.babble {
            for k in 0..n {
                let b = (k as u16).to_le_bytes();
                let c = (self.cycle as u32).to_le_bytes();
                if let Ok(f) = CanFrame::std(
                    cob & 0x7FF,
                    &[0xBA, 0xBB, b[0], b[1], c[0], c[1], c[2], c[3]],
                ) {
                    self.tx.push_back(f);
                }
            }
        }
    }

    fn run_faults(&mut self, now: Duration) {
        let (ended, started) = self.faults.poll(self.cycle);
        for c in ended {
            self.end_fault(&c, now);
        }
        for c in started {
            self.start_fault(&c, now);
        }
    }

    fn start_fault(&mut self, c: &FaultChange, now: Duration) {
        tracing::warn!(
            id = c.id,
            cycle = self.cycle,
            kind = c.fault.kind(),
            fault = %serde_json::to_string(&c.fault).unwrap_or_default(),
            "fault injection: start"
        );
        let now_s = now.as_secs_f64();
        match &c.fault {
            Fault::Silence { node } => {
                if let Some(r) = self.names.get(node) {
                    self.effects.silenced.insert(*r);
                }
            }
            Fault::Freeze { channel } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(channel.index()) {
                    f.frozen = true;
                }
            }),
            Fault::Stale { node, tpdo } => {
                if let Some(cob) = self.tpdo_cob(node, *tpdo) {
                    *self.effects.stale.entry(cob).or_default() += 1;
                }
            }
            Fault::GaugeOffset { axis, nm } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(axis.index()) {
                    f.offset += nm;
                }
            }),
            Fault::GaugeDrift { axis, nm_per_s } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(axis.index()) {
                    // Keep what drifted so far as offset, then drift at the new rate.
                    f.offset += f.drift_per_s * (now_s - f.drift_since_s).max(0.0);
                    f.drift_per_s = *nm_per_s;
                    f.drift_since_s = now_s;
                }
            }),
            Fault::TorqueSpike { axis, nm } => self.effects.spike_nm[axis.index()] = Some(*nm),
            Fault::Spastic {
                from,
                per_s,
                max,
                muscles,
            } => {
                self.effects.spastic = Some(Spasticity {
                    from: *from,
                    per_s: *per_s,
                    max: *max,
                    since_s: now_s,
                    muscles: *muscles,
                });
            }
            Fault::DriveFault { node, code } => {
                let code = *code;
                match self.names.get(node) {
                    Some(NodeRef::DriveA) => {
                        self.drive_a.with_app(now, |a, _| a.inject_fault(code))
                    }
                    Some(NodeRef::DriveB) => {
                        self.drive_b.with_app(now, |a, _| a.inject_fault(code))
                    }
                    _ => {}
                }
            }
            Fault::Garbage { count } => {
                for _ in 0..*count {
                    let r = self.rng.next_u64();
                    let id = (1 + (r % 0x7FF)) as u16;
                    let len = ((r >> 16) % 9) as usize;
                    let data = ((r >> 24) ^ self.rng.next_u64()).to_le_bytes();
                    if let Ok(f) = CanFrame::std(id, &data[..len]) {
                        self.tx.push_back(f);
                    }
                }
            }
            Fault::Unknown { count } => {
                for k in 0..*count {
                    let b = (k as u16).to_le_bytes();
                    let f = match k % 5 {
                        0 => {
                            ext_id(0x18FF_0000 | k).and_then(|id| CanFrame::data(id, &[0xDE, 0xAD]))
                        }
                        1 => CanFrame::std(0x7E5, &[0x04, 0, 0, 0, 0, 0, 0, 0]),
                        2 => CanFrame::std(0x100, &b),
                        3 => CanFrame::std(0x7FF, &[0x55; 8]),
                        _ => std_id(0x181).and_then(|id| CanFrame::remote(id, 8)),
                    };
                    if let Ok(f) = f {
                        self.tx.push_back(f);
                    }
                }
            }
            Fault::DelayPdo { node, delay } => {
                if let Some(r) = self.names.get(node) {
                    self.effects.delay.insert(*r, *delay);
                }
            }
            Fault::Babble { cob_id, per_cycle } => {
                self.effects.babble.push((*cob_id, *per_cycle));
            }
            Fault::Lag { ms } => self.effects.lag_ms.push(*ms),
            Fault::Estop { pressed } => {
                let p = *pressed;
                self.sensor.with_app(now, |app, _| app.set_estop(p));
            }
            Fault::Reboot { node } => match self.names.get(node) {
                Some(NodeRef::DriveA) => self.drive_a.power_cycle(now),
                Some(NodeRef::DriveB) => self.drive_b.power_cycle(now),
                Some(NodeRef::Sensor) => self.sensor.power_cycle(now),
                Some(NodeRef::Instrument) => {
                    if let Some(i) = &mut self.instrument {
                        i.power_cycle(now);
                    }
                }
                None => {}
            },
        }
    }

    fn end_fault(&mut self, c: &FaultChange, now: Duration) {
        tracing::warn!(
            id = c.id,
            cycle = self.cycle,
            kind = c.fault.kind(),
            "fault injection: end"
        );
        let now_s = now.as_secs_f64();
        match &c.fault {
            Fault::Silence { node } => {
                if let Some(r) = self.names.get(node) {
                    self.effects.silenced.remove(r);
                }
            }
            Fault::Freeze { channel } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(channel.index()) {
                    f.frozen = false;
                }
            }),
            Fault::Stale { node, tpdo } => {
                if let Some(cob) = self.tpdo_cob(node, *tpdo)
                    && let Some(n) = self.effects.stale.get_mut(&cob)
                {
                    *n -= 1;
                    if *n == 0 {
                        self.effects.stale.remove(&cob);
                    }
                }
            }
            Fault::GaugeOffset { axis, nm } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(axis.index()) {
                    f.offset -= nm;
                }
            }),
            Fault::GaugeDrift { axis, .. } => self.sensor.with_app(now, |app, _| {
                if let Some(f) = app.fault_mut(axis.index()) {
                    // The drift stops and what it drifted goes away (the gauge is re-tared).
                    f.drift_per_s = 0.0;
                    f.drift_since_s = now_s;
                }
            }),
            Fault::TorqueSpike { axis, .. } => self.effects.spike_nm[axis.index()] = None,
            Fault::Spastic { .. } => {
                // The subject relaxes to the model's resting stimulation (sect. 2.5.5).
                self.effects.spastic = None;
                let rest = self.plant.params().muscles.stimulation;
                self.plant.set_stimulation(MuscleSet::All, rest);
                self.plant.set_stimulation(MuscleSet::Dorsal, self.effort_u);
            }
            Fault::DelayPdo { node, .. } => {
                if let Some(r) = self.names.get(node) {
                    self.effects.delay.remove(r);
                }
            }
            Fault::Babble { cob_id, per_cycle } => {
                if let Some(i) = self
                    .effects
                    .babble
                    .iter()
                    .position(|b| *b == (*cob_id, *per_cycle))
                {
                    self.effects.babble.remove(i);
                }
            }
            Fault::Lag { ms } => {
                if let Some(i) = self.effects.lag_ms.iter().position(|m| m == ms) {
                    self.effects.lag_ms.remove(i);
                }
            }
            Fault::Estop { pressed } => {
                let p = !*pressed;
                self.sensor.with_app(now, |app, _| app.set_estop(p));
            }
            Fault::DriveFault { .. }
            | Fault::Garbage { .. }
            | Fault::Unknown { .. }
            | Fault::Reboot { .. } => {}
        }
    }

    fn tpdo_cob(&self, node: &str, tpdo: u8) -> Option<u16> {
        let r = self.names.get(node)?;
        self.tpdo_cobs
            .get(r)?
            .get(usize::from(tpdo).checked_sub(1)?)
            .copied()
    }

    /// The node id of an emulated node by bus map name.
    pub fn node_id(&self, name: &str) -> Option<NodeId> {
        Some(match self.names.get(name)? {
            NodeRef::DriveA => self.drive_a.id(),
            NodeRef::DriveB => self.drive_b.id(),
            NodeRef::Sensor => self.sensor.id(),
            NodeRef::Instrument => self.instrument.as_ref()?.id(),
        })
    }
}

/// What the sensor node's five channels measure, in [`CHANNELS`](super::sensor::CHANNELS) order.
fn sensed(o: &PlantOutputs) -> [f64; 5] {
    [
        o.torque_a_nm,
        o.torque_b_nm,
        o.angle_a_deg,
        o.angle_b_deg,
        o.angle_s_deg,
    ]
}

/// A drive's fixed properties, its scaling taken from the bus map (the rated torque from the
/// scale of 0x6077, N m per mille; the increments per revolution from that of 0x6064, deg per
/// increment), so that the drive and the map's engineering units agree.
fn drive_config(
    section: &firmware_bridge::busmap::NodeSection,
    peak_torque_nm: f64,
) -> DriveConfig {
    let scale = |index: u16| {
        section
            .tpdo
            .iter()
            .chain(&section.rpdo)
            .flat_map(|p| &p.entry)
            .find(|e| e.index == index && e.scale.is_finite() && e.scale > 0.0)
            .map(|e| e.scale)
    };
    let d = DriveConfig::default();
    DriveConfig {
        peak_torque_nm,
        rated_torque_mnm: scale(0x6077).map_or(d.rated_torque_mnm, |s| (s * 1e6).round() as u32),
        increments_per_rev: scale(0x6064)
            .map_or(d.increments_per_rev, |s| (360.0 / s).round() as u32),
        ..d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn machine(presettle_s: f64) -> Result<SimMachine, MachineError> {
        SimMachine::new(MachineConfig {
            presettle_s,
            ..MachineConfig::new(PlantParams::default())
        })
    }

    #[test]
    fn the_subject_is_switched_on_settled() {
        let settled = machine(SETTLE_S).unwrap();
        let s = settled.outputs();
        // Settled: the neutral lumbar posture (sect. 2.5.3, -25.6 deg), the table at rest.
        assert!(
            (s.lumbar_angle_deg + 25.6).abs() < 0.3,
            "{}",
            s.lumbar_angle_deg
        );
        assert!(s.velocity_a_deg_s.abs() < 0.5, "{}", s.velocity_a_deg_s);
        // 0.2 s more with the table free: the settled subject hardly moves, the raw
        // initial condition does (the transient the settling removes).
        let drift = |presettle_s: f64| {
            let mut m = machine(presettle_s).unwrap();
            let before = m.outputs().lumbar_angle_deg;
            for _ in 0..10 {
                m.plant.step(&DriveCommands::FREE, 0.02);
            }
            (m.plant.outputs().lumbar_angle_deg - before).abs()
        };
        assert!(drift(SETTLE_S) < 0.1, "settled drift {}", drift(SETTLE_S));
        assert!(drift(0.0) > 0.5, "raw drift {}", drift(0.0));
    }

    #[test]
    fn a_settling_time_that_is_not_a_time_is_refused() {
        for bad in [-1.0, f64::NAN, f64::INFINITY, MAX_PRESETTLE_S + 1.0] {
            assert!(
                matches!(machine(bad), Err(MachineError::Presettle(_))),
                "{bad}"
            );
        }
    }
}
