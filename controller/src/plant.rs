//! The simulated plant embedded in `tbm` when no machine is found: `sim-plant`'s runner on a
//! thread of its own, attached to a private virtual bus. The controller talks to it only through
//! that bus, with the same frames as to the machine; linking it here only saves starting a
//! second program. Its simulation-only control channel (the investigator's hands, the subject's
//! effort, faults: `sim_plant::runner::control`) listens on a Unix socket of the instance, which
//! the operator's UI uses in rehearsal.

use std::{
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::Duration,
};

use firmware_bridge::bus::{self, AttachOptions, BusError};
use firmware_bridge::busmap::BusMap;
use sim_plant::{
    nodes::machine::{MachineConfig, MachineError, SimMachine},
    physics::params::{ParamsError, PlantParams},
    runner::{Pacing, RunReport, Runner},
};

/// Why the embedded plant did not start.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// No such virtual subject, or its parameters are invalid.
    #[error("virtual subject: {0}")]
    Subject(#[from] ParamsError),
    /// The emulated machine refused its configuration.
    #[error("simulated machine: {0}")]
    Machine(#[from] MachineError),
    /// The private virtual bus could not be attached.
    #[error("virtual bus: {0}")]
    Bus(#[from] BusError),
    /// The plant's thread could not be started.
    #[error("plant thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The control socket could not be opened.
    #[error("control socket {}: {source}", path.display())]
    Control {
        /// The socket's path.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// A running embedded plant.
pub struct EmbeddedPlant {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<RunReport, BusError>>>,
    /// The bus it is attached to.
    pub url: String,
    /// Its control socket, removed when the plant stops.
    pub control: Option<PathBuf>,
}

impl EmbeddedPlant {
    /// Start the plant for the virtual subject `subject` on `url`, in lock-step or real time; a
    /// `virtual:` bus in the IPC root `ipc_root` (`None`: the one in force); its control
    /// channel on the socket `control` (an old socket there is replaced; `None`: none).
    pub fn start(
        url: &str,
        lockstep: bool,
        subject: &str,
        ipc_root: Option<&Path>,
        control: Option<&Path>,
        busmap: &BusMap,
    ) -> Result<Self, PlantError> {
        let params = PlantParams::subject(subject)?;
        let machine = SimMachine::new(MachineConfig {
            busmap: busmap.clone(),
            ..MachineConfig::new(params)
        })?;
        let mut bus = bus::open(
            url,
            &AttachOptions {
                node_name: "tbm-plant".into(),
                queue_len: 4096,
                ipc_root: ipc_root.map(std::path::Path::to_path_buf),
                ..Default::default()
            },
        )?;
        let period = machine.sync_period();
        let requests = match control {
            Some(path) => Some(sim_plant::runner::control::serve(path).map_err(|source| {
                PlantError::Control {
                    path: path.to_path_buf(),
                    source,
                }
            })?),
            None => None,
        };
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let spawned = std::thread::Builder::new()
            .name("tbm-plant".into())
            .spawn(move || {
                let pacing = if lockstep {
                    Pacing::LockStep
                } else {
                    Pacing::RealTime { tick: period }
                };
                let mut runner = Runner::new(machine, bus.as_mut(), pacing);
                if let Some(rx) = requests {
                    runner = runner.with_control(rx);
                }
                runner.run(&s)
            });
        let thread = match spawned {
            Ok(t) => t,
            Err(e) => {
                if let Some(path) = control {
                    let _ = std::fs::remove_file(path);
                }
                return Err(e.into());
            }
        };
        Ok(Self {
            stop,
            thread: Some(thread),
            url: url.to_string(),
            control: control.map(Path::to_path_buf),
        })
    }

    /// Stop the plant and wait for it (the runner looks at its stop flag every 50 ms).
    pub fn stop(mut self) -> Option<RunReport> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Option<RunReport> {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(path) = self.control.take() {
            let _ = std::fs::remove_file(path);
        }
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
