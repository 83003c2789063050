//! `tbm status`: one look at a running controller's published state, and the trials in the
//! trials folder whose controller died before writing an outcome.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use analysis::trial::{TrialInfo, TrialOutcome};
use anyhow::bail;
use ipc::{LiveState, StateSubscriber};

/// Trial folders under `dir` whose `trial.json` has no outcome, newest start first.
fn without_outcome(dir: &Path) -> Vec<(PathBuf, TrialInfo)> {
    let Ok(listing) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<(PathBuf, TrialInfo)> = listing
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("trial.json").is_file())
        .map(|p| {
            let info = TrialInfo::read(&p);
            (p, info)
        })
        .filter(|(_, i)| i.outcome == TrialOutcome::NoOutcomeYet)
        .collect();
    out.sort_by(|a, b| b.1.start_time.cmp(&a.1.start_time));
    out
}

/// Prints the trials without an outcome: all of them died unless a controller runs a protocol,
/// whose trial is the newest.
fn report_died(trials: &Path, protocol_running: bool) {
    let open = without_outcome(trials);
    for (i, (path, info)) in open.iter().enumerate() {
        if i == 0 && protocol_running {
            continue;
        }
        println!(
            "trial {} (subject {}, {} started {}) ended without an outcome: its controller died; its samples are kept up to the last second",
            path.display(),
            info.subject,
            info.protocol,
            info.start_time
        );
    }
}

/// Print the latest state of `instance`, or say that no controller publishes it; then the trials
/// under `trials` whose controller died.
pub fn run(instance: &ipc::Instance, trials: &Path) -> anyhow::Result<()> {
    let latest = latest_state(instance);
    report_died(
        trials,
        latest
            .as_ref()
            .is_ok_and(|s| s.as_ref().is_some_and(|s| s.protocol_running == 1)),
    );
    print_state(instance, latest?)
}

fn latest_state(instance: &ipc::Instance) -> anyhow::Result<Option<LiveState>> {
    let sub = StateSubscriber::attach(instance)?;
    let end = Instant::now() + Duration::from_secs(1);
    let mut latest: Option<LiveState> = None;
    while Instant::now() < end {
        sub.drain(|s| latest = Some(*s))?;
        if latest.is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(latest)
}

fn print_state(instance: &ipc::Instance, latest: Option<LiveState>) -> anyhow::Result<()> {
    let Some(s) = latest else {
        bail!(
            "no controller publishes on instance {:?} (is `tbm run` running?)",
            instance.name()
        );
    };
    let plant = if s.simulated == 1 {
        "SIMULATED PLANT"
    } else {
        "HARDWARE"
    };
    let safety = match s.safety {
        0 => "armed".to_string(),
        1 => "WARNING".to_string(),
        _ => format!("TRIPPED {}", s.trip_cause.as_str()),
    };
    println!("{plant} on {}", s.bus.as_str());
    println!("cycle {}  t {:.2} s  safety {safety}", s.cycle, s.t_s);
    println!(
        "M_A {:.2} N m (limit {:.0})  M_B {:.2} N m (limit {:.0})  phi_A {:.2} deg  phi_B {:.2} deg  phi_S {:.2} deg  lumbar {:.2} deg",
        s.torque_a_nm,
        s.limit_torque_a_nm,
        s.torque_b_nm,
        s.limit_torque_b_nm,
        s.angle_a_deg,
        s.angle_b_deg,
        s.angle_s_deg,
        s.lumbar_deg
    );
    println!(
        "protocol {} {}  repetition {}/{}  elapsed {:.1} s  overruns {}  incomplete cycles {}",
        s.protocol.as_str(),
        if s.protocol_running == 1 {
            "running"
        } else {
            "not running"
        },
        s.repetition,
        s.repetitions_total,
        s.elapsed_s,
        s.overruns,
        s.incomplete_cycles
    );
    Ok(())
}
