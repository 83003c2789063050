//! [`Master`]: the CANopen master's parts behind one sans-IO interface (quinn-proto style).
//!
//! Frames go in with [`Master::handle_frame`], deadlines with [`Master::handle_timeout`];
//! frames to send come out of [`Master::poll_transmit`], events out of [`Master::poll_event`],
//! and [`Master::poll_timeout`] says when to call back. The caller owns the bus and the clock.

use super::QUEUE_CAPACITY;
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use super::emcy::{EmcyError, Emergency};
use super::heartbeat::{
    DEFAULT_HEARTBEAT_PERIOD, DEFAULT_HEARTBEAT_TIMEOUT, HeartbeatConsumer, HeartbeatEvent,
    HeartbeatProducer, Liveness,
};
use super::nmt::{NmtCommand, NmtError, NmtState, NmtTarget, decode_heartbeat, encode_nmt};
use super::node_id::{
    COB_NMT, COB_SYNC, CobFunction, NodeId, classify, heartbeat_cob_id, std_frame,
};
use super::pdo::{PdoError, PdoMapping, PdoValues};
use super::sdo::{DEFAULT_SDO_TIMEOUT, ProtocolError, SdoClient, SdoEvent, SdoOp, TransferId};
use super::sync::{SyncConfig, SyncProducer};
use crate::frame::{CanFrame, FrameKind};

/// A node the master watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeConfig {
    /// Its id.
    pub id: NodeId,
    /// Its heartbeat consumer time (zero: states tracked, loss never reported).
    pub heartbeat_timeout: Duration,
}

/// A PDO with its COB-ID and mapping: a node's TPDO the master receives, or an RPDO it sends.
#[derive(Debug, Clone, PartialEq)]
pub struct PdoConfig {
    /// COB-ID (11 bits).
    pub cob_id: u16,
    /// The node that sends (TPDO) or receives (RPDO) it.
    pub node: NodeId,
    /// The mapping.
    pub mapping: PdoMapping,
}

/// The master's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterConfig {
    /// The master's own node id (its heartbeat COB-ID is 0x700 + id).
    pub node_id: NodeId,
    /// SYNC producer, if the master produces SYNC.
    pub sync: Option<SyncConfig>,
    /// Own heartbeat period (zero: none).
    pub heartbeat_period: Duration,
    /// SDO response timeout.
    pub sdo_timeout: Duration,
    /// Watched nodes.
    pub nodes: Vec<NodeConfig>,
    /// TPDOs of the nodes, decoded into [`MasterEvent::Pdo`].
    pub tpdos: Vec<PdoConfig>,
    /// RPDOs of the nodes, packed by [`Master::send_pdo`].
    pub rpdos: Vec<PdoConfig>,
}

impl MasterConfig {
    /// Defaults: SYNC every 20 ms without counter, heartbeat every 100 ms, SDO timeout
    /// 500 ms, no nodes, no PDOs.
    pub fn new(node_id: NodeId) -> Self {
        Self {
            node_id,
            sync: Some(SyncConfig::default()),
            heartbeat_period: DEFAULT_HEARTBEAT_PERIOD,
            sdo_timeout: DEFAULT_SDO_TIMEOUT,
            nodes: vec![],
            tpdos: vec![],
            rpdos: vec![],
        }
    }

    /// Watch `node` with the default heartbeat consumer time (300 ms).
    pub fn with_node(mut self, node: NodeId) -> Self {
        self.nodes.push(NodeConfig {
            id: node,
            heartbeat_timeout: DEFAULT_HEARTBEAT_TIMEOUT,
        });
        self
    }
}

/// Something the master observed.
#[derive(Debug, Clone, PartialEq)]
pub enum MasterEvent {
    /// A heartbeat consumer's event (start of monitoring, state change, loss, reboot).
    Heartbeat(HeartbeatEvent),
    /// An SDO transfer finished.
    Sdo(SdoEvent),
    /// A TPDO arrived, decoded into engineering values in mapping order.
    Pdo {
        /// Sending node.
        node: NodeId,
        /// COB-ID.
        cob_id: u16,
        /// One value per mapped entry.
        values: PdoValues<f64>,
    },
    /// An emergency message.
    Emergency {
        /// Sending node.
        node: NodeId,
        /// The message.
        emergency: Emergency,
    },
    /// The SYNC producer was called late and skipped periods.
    SyncOverrun {
        /// Periods skipped before the SYNC just sent.
        missed: u64,
    },
    /// A frame on one of the master's own COB-IDs (NMT, SYNC, its heartbeat, an RPDO, an SDO
    /// request) that it did not send: a second master on the bus. A bus never hands an endpoint
    /// its own frames back (`recv_own` off), so every such frame is someone else's.
    ForeignFrame {
        /// The COB-ID.
        cob_id: u16,
    },
}

/// Why a received frame was not consumed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RxError {
    /// Extended, remote or error frame: nothing the master consumes.
    #[error("not a standard data frame: {0}")]
    NotStandardData(CanFrame),
    /// A COB-ID the master has no use for (not a configured TPDO, nor an EMCY, heartbeat or
    /// SDO response of a node).
    #[error("unknown COB-ID {0:#05x}")]
    UnknownCobId(u16),
    /// A bad heartbeat.
    #[error("heartbeat of node {node}: {error}")]
    Heartbeat {
        /// Node.
        node: NodeId,
        /// Why.
        error: NmtError,
    },
    /// A bad or unexpected SDO response.
    #[error("SDO response of node {node}: {error}")]
    Sdo {
        /// Node.
        node: NodeId,
        /// Why.
        error: ProtocolError,
    },
    /// A TPDO that does not fit its mapping.
    #[error("PDO {cob_id:#05x}: {error}")]
    Pdo {
        /// COB-ID.
        cob_id: u16,
        /// Why.
        error: PdoError,
    },
    /// A bad emergency frame.
    #[error("EMCY of node {node}: {error}")]
    Emcy {
        /// Node.
        node: NodeId,
        /// Why.
        error: EmcyError,
    },
}

/// Why a PDO could not be sent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TxError {
    /// No RPDO with this COB-ID is configured.
    #[error("no RPDO with COB-ID {0:#05x} is configured")]
    UnknownPdo(u16),
    /// The values do not fit the mapping.
    #[error("PDO {cob_id:#05x}: {error}")]
    Pdo {
        /// COB-ID.
        cob_id: u16,
        /// Why.
        error: PdoError,
    },
}

/// The CANopen master: NMT, SYNC and heartbeat producer, heartbeat consumers, SDO clients,
/// PDO codec and EMCY decoding.
#[derive(Debug)]
pub struct Master {
    config: MasterConfig,
    sync: Option<SyncProducer>,
    heartbeat: HeartbeatProducer,
    heartbeat_silenced: bool,
    consumers: BTreeMap<NodeId, HeartbeatConsumer>,
    sdo: BTreeMap<NodeId, SdoClient>,
    tpdos: BTreeMap<u16, (NodeId, PdoMapping)>,
    rpdos: BTreeMap<u16, PdoMapping>,
    next_transfer: u64,
    transmit: VecDeque<CanFrame>,
    events: VecDeque<MasterEvent>,
}

impl Master {
    /// A master with this configuration; its producers start with [`Master::start`].
    pub fn new(config: MasterConfig) -> Self {
        let consumers = config
            .nodes
            .iter()
            .map(|n| (n.id, HeartbeatConsumer::new(n.id, n.heartbeat_timeout)))
            .collect();
        let tpdos = config
            .tpdos
            .iter()
            .map(|p| (p.cob_id, (p.node, p.mapping.clone())))
            .collect();
        let rpdos = config
            .rpdos
            .iter()
            .map(|p| (p.cob_id, p.mapping.clone()))
            .collect();
        Self {
            sync: config.sync.map(SyncProducer::new),
            heartbeat: HeartbeatProducer::new(
                config.node_id,
                config.heartbeat_period,
                NmtState::Operational,
            ),
            heartbeat_silenced: false,
            consumers,
            sdo: BTreeMap::new(),
            tpdos,
            rpdos,
            next_transfer: 0,
            transmit: VecDeque::with_capacity(QUEUE_CAPACITY),
            events: VecDeque::with_capacity(QUEUE_CAPACITY),
            config,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MasterConfig {
        &self.config
    }

    /// Start the SYNC and heartbeat producers: the first of each is due at `now`.
    pub fn start(&mut self, now: Duration) {
        if let Some(s) = &mut self.sync {
            s.start(now);
        }
        self.heartbeat.start(now);
    }

    /// Stop the SYNC producer (the heartbeat goes on).
    pub fn stop_sync(&mut self) {
        if let Some(s) = &mut self.sync {
            s.stop();
        }
    }

    /// Stop both producers.
    pub fn stop(&mut self) {
        self.stop_sync();
        self.heartbeat.stop();
    }

    /// Silence the master's own heartbeat (`true`) or let it go on (`false`, the first one due
    /// at `now`): the safety stop ladder's way to make every node's heartbeat consumer (0x1016)
    /// fire its reaction.
    pub fn silence_heartbeat(&mut self, silenced: bool, now: Duration) {
        if silenced == self.heartbeat_silenced {
            return;
        }
        self.heartbeat_silenced = silenced;
        if silenced {
            self.heartbeat.stop();
        } else {
            self.heartbeat.start(now);
        }
    }

    /// Whether the master's heartbeat is silenced.
    pub fn heartbeat_silenced(&self) -> bool {
        self.heartbeat_silenced
    }

    /// Queue an NMT command.
    pub fn nmt(&mut self, command: NmtCommand, target: NmtTarget) {
        self.transmit.push_back(encode_nmt(command, target));
    }

    /// Queue an SDO transfer to `node` (one per node at a time; the rest wait in order).
    pub fn sdo(&mut self, node: NodeId, op: SdoOp, now: Duration) -> TransferId {
        let id = TransferId(self.next_transfer);
        self.next_transfer += 1;
        let timeout = self.config.sdo_timeout;
        self.sdo
            .entry(node)
            .or_insert_with(|| SdoClient::new(node, timeout))
            .submit(id, op, now);
        self.collect();
        id
    }

    /// Queue the RPDO `cob_id` packed from engineering values, one per mapped entry.
    pub fn send_pdo(&mut self, cob_id: u16, values: &[f64]) -> Result<(), TxError> {
        let mapping = self.rpdos.get(&cob_id).ok_or(TxError::UnknownPdo(cob_id))?;
        let bytes = mapping
            .pack(values)
            .map_err(|error| TxError::Pdo { cob_id, error })?;
        self.transmit.push_back(std_frame(cob_id, bytes.as_bytes()));
        Ok(())
    }

    /// The RPDO mapping of `cob_id`.
    pub fn rpdo_mapping(&self, cob_id: u16) -> Option<&PdoMapping> {
        self.rpdos.get(&cob_id)
    }

    /// The TPDO mapping of `cob_id`.
    pub fn tpdo_mapping(&self, cob_id: u16) -> Option<&PdoMapping> {
        self.tpdos.get(&cob_id).map(|(_, m)| m)
    }

    /// The NMT state `node` reported last (boot-up included), if it is watched and spoke.
    pub fn node_state(&self, node: NodeId) -> Option<NmtState> {
        self.consumers.get(&node).and_then(HeartbeatConsumer::state)
    }

    /// When `node`'s last heartbeat or boot-up arrived; `None` before the first or if it is not
    /// watched.
    pub fn heartbeat_heard_at(&self, node: NodeId) -> Option<Duration> {
        self.consumers
            .get(&node)
            .and_then(HeartbeatConsumer::heard_at)
    }

    /// Whether `node`'s heartbeat is awaited, alive or lost; `None` if it is not watched.
    pub fn liveness(&self, node: NodeId) -> Option<Liveness> {
        self.consumers.get(&node).map(HeartbeatConsumer::liveness)
    }

    /// Feed a received frame.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) -> Result<(), RxError> {
        let result = self.dispatch(frame, now);
        self.collect();
        result
    }

    /// Whether `cob_id` is one the master itself sends on.
    pub fn is_own_cob_id(&self, cob_id: u16) -> bool {
        cob_id == COB_NMT
            || (self.sync.is_some() && cob_id == COB_SYNC)
            || cob_id == heartbeat_cob_id(self.config.node_id)
            || self.rpdos.contains_key(&cob_id)
            || matches!(classify(cob_id), Some(CobFunction::SdoRequest(n)) if self.consumers.contains_key(&n))
    }

    fn dispatch(&mut self, frame: &CanFrame, now: Duration) -> Result<(), RxError> {
        let cob_id = match (frame.kind(), frame.std_id()) {
            (FrameKind::Data, Some(id)) => id,
            _ => return Err(RxError::NotStandardData(*frame)),
        };
        if self.is_own_cob_id(cob_id) {
            self.events.push_back(MasterEvent::ForeignFrame { cob_id });
            return Ok(());
        }
        let payload = frame.payload();
        if let Some((node, mapping)) = self.tpdos.get(&cob_id) {
            let values = mapping
                .unpack(payload)
                .map_err(|error| RxError::Pdo { cob_id, error })?;
            self.events.push_back(MasterEvent::Pdo {
                node: *node,
                cob_id,
                values,
            });
            return Ok(());
        }
        match classify(cob_id) {
            Some(CobFunction::Heartbeat(node)) => {
                let Some(consumer) = self.consumers.get_mut(&node) else {
                    return Err(RxError::UnknownCobId(cob_id));
                };
                let state = decode_heartbeat(payload)
                    .map_err(|error| RxError::Heartbeat { node, error })?;
                consumer.handle_heartbeat(state, now);
                Ok(())
            }
            Some(CobFunction::SdoResponse(node)) => match self.sdo.get_mut(&node) {
                Some(client) => client
                    .handle_response(payload, now)
                    .map_err(|error| RxError::Sdo { node, error }),
                None => Err(RxError::Sdo {
                    node,
                    error: ProtocolError::Unsolicited,
                }),
            },
            Some(CobFunction::Emcy(node)) => {
                let emergency =
                    Emergency::decode(payload).map_err(|error| RxError::Emcy { node, error })?;
                self.events
                    .push_back(MasterEvent::Emergency { node, emergency });
                Ok(())
            }
            _ => Err(RxError::UnknownCobId(cob_id)),
        }
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due next.
    pub fn poll_timeout(&self) -> Option<Duration> {
        let sync = self.sync.as_ref().and_then(SyncProducer::poll_timeout);
        let hb = self.heartbeat.poll_timeout();
        let consumers = self
            .consumers
            .values()
            .filter_map(HeartbeatConsumer::poll_timeout);
        let sdo = self.sdo.values().filter_map(SdoClient::poll_timeout);
        [sync, hb]
            .into_iter()
            .flatten()
            .chain(consumers)
            .chain(sdo)
            .min()
    }

    /// Run everything due at `now`: SYNC, own heartbeat, heartbeat deadlines, SDO timeouts.
    pub fn handle_timeout(&mut self, now: Duration) {
        if let Some(tick) = self.sync.as_mut().and_then(|s| s.handle_timeout(now)) {
            self.transmit.push_back(tick.frame);
            if tick.missed > 0 {
                self.events.push_back(MasterEvent::SyncOverrun {
                    missed: tick.missed,
                });
            }
        }
        if let Some(f) = self.heartbeat.handle_timeout(now) {
            self.transmit.push_back(f);
        }
        for c in self.consumers.values_mut() {
            c.handle_timeout(now);
        }
        for s in self.sdo.values_mut() {
            s.handle_timeout(now);
        }
        self.collect();
    }

    /// The next frame to send.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        self.transmit.pop_front()
    }

    /// The next event.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<MasterEvent> {
        self.events.pop_front()
    }

    /// Move the parts' frames and events into the master's queues; a reboot cancels the
    /// node's SDO transfers (its server forgot them).
    fn collect(&mut self) {
        for c in self.consumers.values_mut() {
            while let Some(e) = c.poll_event() {
                if let HeartbeatEvent::Rebooted { node } = e
                    && let Some(s) = self.sdo.get_mut(&node)
                {
                    s.cancel_all();
                }
                self.events.push_back(MasterEvent::Heartbeat(e));
            }
        }
        for s in self.sdo.values_mut() {
            while let Some(f) = s.poll_transmit() {
                self.transmit.push_back(f);
            }
            while let Some(e) = s.poll_event() {
                self.events.push_back(MasterEvent::Sdo(e));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::ObjectAddress;
    use crate::canopen::nmt::encode_heartbeat;
    use crate::canopen::pdo::PdoEntry;
    use crate::canopen::sdo::{InitData, SdoDone, SdoRequest, SdoResponse};
    use crate::frame::ext_id;
    use proptest::prelude::*;

    const MS: Duration = Duration::from_millis(1);

    fn n(id: u8) -> NodeId {
        NodeId::new(id).unwrap()
    }

    fn master() -> Master {
        let mut c = MasterConfig::new(n(127)).with_node(n(1)).with_node(n(3));
        c.tpdos.push(PdoConfig {
            cob_id: 0x181,
            node: n(1),
            mapping: PdoMapping::new(vec![
                PdoEntry::raw(ObjectAddress::new(0x6041, 0), 16, false),
                PdoEntry::raw(ObjectAddress::new(0x6077, 0), 16, true).scaled(0.1, 0.0),
            ])
            .unwrap(),
        });
        c.rpdos.push(PdoConfig {
            cob_id: 0x201,
            node: n(1),
            mapping: PdoMapping::new(vec![
                PdoEntry::raw(ObjectAddress::new(0x6040, 0), 16, false),
                PdoEntry::raw(ObjectAddress::new(0x6071, 0), 16, true).scaled(0.1, 0.0),
            ])
            .unwrap(),
        });
        Master::new(c)
    }

    fn frames(m: &mut Master) -> Vec<String> {
        std::iter::from_fn(|| m.poll_transmit())
            .map(|f| f.to_string())
            .collect()
    }

    fn events(m: &mut Master) -> Vec<MasterEvent> {
        std::iter::from_fn(|| m.poll_event()).collect()
    }

    /// Lock-step: 20 ms cycles with a manual clock; SYNC each cycle, heartbeat every fifth.
    #[test]
    fn cycle_in_lock_step() {
        let mut m = master();
        let mut now = Duration::from_secs(10);
        m.start(now);
        let mut sent = vec![];
        for _ in 0..10 {
            assert_eq!(m.poll_timeout(), Some(now));
            m.handle_timeout(now);
            sent.extend(frames(&mut m));
            now += 20 * MS;
        }
        assert_eq!(sent.iter().filter(|f| *f == "080#").count(), 10);
        assert_eq!(sent.iter().filter(|f| *f == "77F#05").count(), 2);
        assert_eq!(sent[0], "080#");
        assert!(events(&mut m).is_empty());
    }

    #[test]
    fn nmt_pdo_and_emcy() {
        let mut m = master();
        m.nmt(NmtCommand::Start, NmtTarget::All);
        m.send_pdo(0x201, &[15.0, -12.5]).unwrap();
        assert_eq!(frames(&mut m), ["000#0100", "201#0F0083FF"]);
        assert_eq!(m.send_pdo(0x202, &[]), Err(TxError::UnknownPdo(0x202)));
        assert!(matches!(
            m.send_pdo(0x201, &[1.0]),
            Err(TxError::Pdo { .. })
        ));

        let t = CanFrame::std(0x181, &[0x27, 0x06, 0x2C, 0x01]).unwrap();
        m.handle_frame(&t, Duration::ZERO).unwrap();
        let e = CanFrame::std(0x083, &[0x10, 0x23, 0x03, 0, 0, 0, 0, 0]).unwrap();
        m.handle_frame(&e, Duration::ZERO).unwrap();
        let ev = events(&mut m);
        assert_eq!(
            ev[0],
            MasterEvent::Pdo {
                node: n(1),
                cob_id: 0x181,
                values: PdoValues::from_slice(&[0x0627 as f64, 30.0])
            }
        );
        assert!(matches!(
            ev[1],
            MasterEvent::Emergency { node, emergency } if node == n(3) && emergency.code == 0x2310
        ));
    }

    #[test]
    fn bad_frames_are_typed_errors() {
        let mut m = master();
        let now = Duration::ZERO;
        // Truncated PDO, wrong length.
        let t = CanFrame::std(0x181, &[0x27, 0x06, 0x2C]).unwrap();
        assert_eq!(
            m.handle_frame(&t, now),
            Err(RxError::Pdo {
                cob_id: 0x181,
                error: PdoError::Truncated {
                    expected: 4,
                    got: 3
                }
            })
        );
        // Unknown COB-ID: an unmapped TPDO, a node not watched, LSS.
        for id in [0x281u16, 0x705, 0x7E5] {
            let f = CanFrame::std(id, &[0]).unwrap();
            assert_eq!(m.handle_frame(&f, now), Err(RxError::UnknownCobId(id)));
        }
        // Wrong DLC on heartbeat, EMCY, SDO.
        let f = CanFrame::std(0x701, &[5, 5]).unwrap();
        assert!(matches!(
            m.handle_frame(&f, now),
            Err(RxError::Heartbeat { .. })
        ));
        let f = CanFrame::std(0x081, &[1]).unwrap();
        assert_eq!(
            m.handle_frame(&f, now),
            Err(RxError::Emcy {
                node: n(1),
                error: EmcyError::WrongLength(1)
            })
        );
        let f = CanFrame::std(0x581, &[0x60; 8]).unwrap();
        assert_eq!(
            m.handle_frame(&f, now),
            Err(RxError::Sdo {
                node: n(1),
                error: ProtocolError::Unsolicited
            })
        );
        let f = CanFrame::data(ext_id(0x181).unwrap(), &[]).unwrap();
        assert!(matches!(
            m.handle_frame(&f, now),
            Err(RxError::NotStandardData(_))
        ));
        assert!(events(&mut m).is_empty());
    }

    #[test]
    fn sdo_through_the_master_and_abort_on_timeout() {
        let mut m = master();
        let now = Duration::ZERO;
        let a = m.sdo(
            n(1),
            SdoOp::Read {
                object: ObjectAddress::new(0x6041, 0),
            },
            now,
        );
        let b = m.sdo(
            n(1),
            SdoOp::Read {
                object: ObjectAddress::new(0x6061, 0),
            },
            now,
        );
        assert_eq!(frames(&mut m), ["601#4041600000000000"]);
        let r = SdoResponse::InitiateUpload {
            object: ObjectAddress::new(0x6041, 0),
            data: InitData::expedited(&[0x40, 0x02]).unwrap(),
        };
        m.handle_frame(&r.to_frame(n(1)), 5 * MS).unwrap();
        assert_eq!(frames(&mut m), ["601#4061600000000000"]);
        assert_eq!(
            events(&mut m),
            [MasterEvent::Sdo(SdoEvent {
                id: a,
                node: n(1),
                object: ObjectAddress::new(0x6041, 0),
                result: Ok(SdoDone::Read(vec![0x40, 0x02]))
            })]
        );
        assert_eq!(m.poll_timeout(), Some(505 * MS));
        m.handle_timeout(505 * MS);
        let abort = SdoRequest::Abort {
            object: ObjectAddress::new(0x6061, 0),
            code: crate::canopen::sdo::AbortCode::Timeout,
        };
        assert_eq!(frames(&mut m), [abort.to_frame(n(1)).to_string()]);
        assert!(matches!(
            &events(&mut m)[..],
            [MasterEvent::Sdo(SdoEvent { id, result: Err(_), .. })] if *id == b
        ));
    }

    #[test]
    fn heartbeat_loss_and_reboot_cancel_sdo() {
        let mut m = master();
        let mut now = Duration::ZERO;
        m.handle_frame(&encode_heartbeat(n(1), NmtState::PreOperational), now)
            .unwrap();
        assert_eq!(m.node_state(n(1)), Some(NmtState::PreOperational));
        assert_eq!(m.liveness(n(1)), Some(Liveness::Alive));
        let _ = m.sdo(
            n(1),
            SdoOp::Read {
                object: ObjectAddress::new(0x1000, 0),
            },
            now,
        );
        let _ = frames(&mut m);
        let _ = events(&mut m);
        now += 100 * MS;
        m.handle_frame(&encode_heartbeat(n(1), NmtState::BootUp), now)
            .unwrap();
        let ev = events(&mut m);
        assert!(matches!(
            &ev[..],
            [
                MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { .. }),
                MasterEvent::Sdo(SdoEvent {
                    result: Err(crate::canopen::sdo::SdoError::Cancelled),
                    ..
                }),
            ]
        ));
        m.handle_frame(&encode_heartbeat(n(1), NmtState::PreOperational), now)
            .unwrap();
        let _ = events(&mut m);
        m.handle_timeout(now + 300 * MS);
        assert!(matches!(
            &events(&mut m)[..],
            [MasterEvent::Heartbeat(HeartbeatEvent::Lost { .. })]
        ));
    }

    proptest! {
        #[test]
        fn any_frame_is_handled_without_panic(id in 0u16..=0x7FF, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let mut m = master();
            let _ = m.sdo(n(1), SdoOp::Write { object: ObjectAddress::new(0x2000, 0), data: vec![1; 9] }, Duration::ZERO);
            let f = CanFrame::std(id, &data).unwrap();
            let _ = m.handle_frame(&f, Duration::ZERO);
            m.handle_timeout(Duration::from_secs(1));
            while m.poll_transmit().is_some() {}
            while m.poll_event().is_some() {}
        }
    }
}
