//! What the controller's bus tests share: a headless static hold ready to run on a private bus.
#![allow(dead_code)]

use std::path::Path;

use controller::executor::{Executor, Presence, TrialPlan, TrialSettings};
use controller::rt::Timing;
use firmware_bridge::bus::{self, AttachOptions, Bus};
use firmware_bridge::busmap::BusMap;
use protocols::protocol::{ProtocolSpec, SubjectSetup};
use safety::Limits;

/// A headless executor planned for one static hold at -40 deg for `hold_s` (subject `subject`,
/// ROM flexion extreme -25 deg), its trial under `out`, on the simulated plant at `url`.
pub fn static_hold_executor(
    out: &Path,
    url: &str,
    timing: Timing,
    hold_s: f64,
    subject: &str,
) -> Executor {
    let map = BusMap::builtin();
    let settings = TrialSettings {
        out_dir: out.to_path_buf(),
        simulated: true,
        bus_url: url.to_string(),
        bus_iface: "test".into(),
        busmap: serde_json::Value::Null,
        commissioning: serde_json::Value::Null,
        sim_columns: controller::bridge::sim_columns(&map),
        timing,
    };
    let spec = ProtocolSpec::from_toml(&format!(
        "protocol = \"static_hold\"\nangle_a_deg = -40.0\nrepetitions = 1\nhold_s = {hold_s:?}\n"
    ))
    .unwrap();
    Executor::new(Limits::default(), settings, Presence::Headless)
        .unwrap()
        .with_plan(vec![TrialPlan {
            spec,
            subject: subject.into(),
            note: String::new(),
        }])
        .with_subject(SubjectSetup {
            neutral_angle_a_deg: None,
            rom_flexion_angle_a_deg: Some(-25.0),
            rom_extension_angle_a_deg: None,
            length_b_deg: 0.0,
        })
}

/// `node_name`'s end of the virtual bus `url`, with a queue for a whole babbling cycle.
pub fn attach(url: &str, node_name: &str) -> Box<dyn Bus> {
    bus::open(
        url,
        &AttachOptions {
            node_name: node_name.into(),
            queue_len: 4096,
            ..Default::default()
        },
    )
    .unwrap()
}

/// The default virtual subject's machine, as the plant thread runs it.
pub fn default_machine() -> sim_plant::nodes::SimMachine {
    use sim_plant::nodes::{MachineConfig, SimMachine};
    use sim_plant::physics::PlantParams;
    SimMachine::new(MachineConfig::new(PlantParams::subject("default").unwrap())).unwrap()
}
