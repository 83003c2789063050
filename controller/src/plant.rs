//! The simulated plant embedded in `tbm` when no machine is found: `sim-plant`'s runner on a
//! thread of its own, attached to a private virtual bus. The controller talks to it only through
//! that bus, with the same frames as to the machine; linking it here only saves starting a
//! second program.

use std::{
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::Duration,
};

use firmware_bridge::bus::{self, AttachOptions, BusError};
use sim_plant::{
    nodes::machine::{MachineConfig, SimMachine},
    physics::params::PlantParams,
    runner::{Pacing, RunReport, Runner},
};

/// A running embedded plant.
pub struct EmbeddedPlant {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<RunReport, BusError>>>,
    /// The bus it is attached to.
    pub url: String,
}

impl EmbeddedPlant {
    /// Start the plant for the virtual subject `subject` on `url`, in lock-step or real time.
    pub fn start(url: &str, lockstep: bool, subject: &str) -> Result<Self, String> {
        let params = PlantParams::subject(subject).map_err(|e| e.to_string())?;
        let machine = SimMachine::new(MachineConfig::new(params)).map_err(|e| e.to_string())?;
        let mut bus = bus::open(
            url,
            &AttachOptions {
                node_name: "tbm-plant".into(),
                queue_len: 4096,
                ..Default::default()
            },
        )
        .map_err(|e| e.to_string())?;
        let period = machine.sync_period();
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("tbm-plant".into())
            .spawn(move || {
                let pacing = if lockstep {
                    Pacing::LockStep
                } else {
                    Pacing::RealTime { tick: period }
                };
                Runner::new(machine, bus.as_mut(), pacing).run(&s)
            })
            .map_err(|e| e.to_string())?;
        Ok(Self {
            stop,
            thread: Some(thread),
            url: url.to_string(),
        })
    }

    /// Stop the plant and wait for it (the runner looks at its stop flag every 50 ms).
    pub fn stop(mut self) -> Option<RunReport> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Option<RunReport> {
        self.stop.store(true, Ordering::Relaxed);
        let t = self.thread.take()?;
        match t.join() {
            Ok(Ok(r)) => Some(r),
            Ok(Err(e)) => {
                tracing::error!("simulated plant stopped with a bus error: {e}");
                None
            }
            Err(_) => {
                tracing::error!("simulated plant thread panicked");
                None
            }
        }
    }
}

impl Drop for EmbeddedPlant {
    fn drop(&mut self) {
        let _ = self.shutdown();
        // Let the iceoryx2 node of the plant go away before the bus is reused.
        std::thread::sleep(Duration::from_millis(1));
    }
}
