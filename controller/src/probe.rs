//! Hardware or simulation: look for the machine's nodes on the SocketCAN interfaces.
//!
//! The probe only listens (it sends nothing onto a bus it does not know): the machine's nodes
//! produce heartbeats every 100 ms, so a listening window of a few periods finds them. When no
//! interface carries them, `tbm` starts the simulated plant and says so everywhere.

use std::{
    collections::BTreeSet,
    path::Path,
    time::{Duration, Instant},
};

use firmware_bridge::{
    bus::{AttachOptions, Bus, BusEvent, socketcan::SocketCanBus},
    busmap::BusMap,
};

/// Linux `ARPHRD_CAN`: the link type of CAN interfaces in `/sys/class/net/*/type`.
const ARPHRD_CAN: &str = "280";

/// What the probe found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProbeResult {
    /// The machine answers on this interface (`socketcan:IFACE`).
    Hardware {
        /// The bus URL.
        url: String,
    },
    /// No interface carries all of the machine's nodes; why, per interface tried.
    NotFound {
        /// `(interface, what was seen or why it failed)`.
        tried: Vec<(String, String)>,
    },
}

impl ProbeResult {
    /// One sentence for the operator.
    pub fn describe(&self) -> String {
        match self {
            ProbeResult::Hardware { url } => format!("machine found on {url}"),
            ProbeResult::NotFound { tried } if tried.is_empty() => {
                "no CAN interface on this machine".to_string()
            }
            ProbeResult::NotFound { tried } => {
                let parts: Vec<String> = tried.iter().map(|(i, w)| format!("{i}: {w}")).collect();
                format!("machine not found ({})", parts.join("; "))
            }
        }
    }
}

/// The CAN interfaces the kernel lists.
pub fn can_interfaces(sys_class_net: &Path) -> Vec<String> {
    let Ok(dir) = std::fs::read_dir(sys_class_net) else {
        return Vec::new();
    };
    let mut out: Vec<String> = dir
        .filter_map(Result::ok)
        .filter(|e| {
            std::fs::read_to_string(e.path().join("type"))
                .map(|t| t.trim() == ARPHRD_CAN)
                .unwrap_or(false)
        })
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    out.sort();
    out
}

/// The node ids whose heartbeat (0x700 + id) is seen on `bus` within `window`.
pub fn listen_for_heartbeats(bus: &mut dyn Bus, window: Duration) -> BTreeSet<u8> {
    let end = Instant::now() + window;
    let mut seen = BTreeSet::new();
    loop {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        if let Ok(Some(BusEvent::Frame(f))) = bus.recv(left)
            && let Some(id) = f.std_id()
            && (0x701..=0x77F).contains(&id)
            && f.dlc() == 1
        {
            seen.insert((id - 0x700) as u8);
        }
    }
    seen
}

/// The hardware nodes the bus map expects (simulation-only nodes excluded).
pub fn expected_nodes(map: &BusMap) -> BTreeSet<u8> {
    map.nodes
        .iter()
        .filter(|n| !n.simulation_only)
        .map(|n| n.id)
        .collect()
}

/// Look on every CAN interface for the machine's nodes, listening `window` on each.
pub fn find_machine(map: &BusMap, window: Duration) -> ProbeResult {
    let expected = expected_nodes(map);
    let mut tried = Vec::new();
    for iface in can_interfaces(Path::new("/sys/class/net")) {
        match SocketCanBus::open(&iface, &AttachOptions::default()) {
            Ok(mut bus) => {
                let seen = listen_for_heartbeats(&mut bus, window);
                if expected.is_subset(&seen) {
                    return ProbeResult::Hardware {
                        url: format!("socketcan:{iface}"),
                    };
                }
                tried.push((
                    iface,
                    format!("heartbeats of nodes {seen:?}, expected {expected:?}"),
                ));
            }
            Err(e) => tried.push((iface, e.message)),
        }
    }
    ProbeResult::NotFound { tried }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_bridge::{bus::inproc::InProcHub, frame::CanFrame};

    #[test]
    fn heartbeats_identify_the_nodes() {
        let hub = InProcHub::new();
        let mut probe = hub.attach(&AttachOptions::default());
        let mut nodes = hub.attach(&AttachOptions::default());
        for id in [1u16, 2, 3] {
            nodes
                .send(&CanFrame::std(0x700 + id, &[0x05]).unwrap())
                .unwrap();
        }
        nodes.send(&CanFrame::std(0x181, &[1, 2]).unwrap()).unwrap();
        let seen = listen_for_heartbeats(&mut probe, Duration::from_millis(50));
        assert_eq!(seen, BTreeSet::from([1, 2, 3]));
        assert!(expected_nodes(&BusMap::builtin()).is_subset(&seen));
    }

    #[test]
    fn interfaces_are_found_by_link_type() {
        let dir = std::env::temp_dir().join(format!("tbm-sysnet-{}", std::process::id()));
        for (name, t) in [("can0", "280"), ("eth0", "1"), ("vcan0", "280\n")] {
            std::fs::create_dir_all(dir.join(name)).unwrap();
            std::fs::write(dir.join(name).join("type"), t).unwrap();
        }
        assert_eq!(
            can_interfaces(&dir),
            vec!["can0".to_string(), "vcan0".to_string()]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn on_this_kind_of_machine_the_probe_explains_itself() {
        let r = find_machine(&BusMap::builtin(), Duration::from_millis(10));
        assert!(!r.describe().is_empty());
    }
}
