//! `tbm status`: one look at a running controller's published state.

use std::time::{Duration, Instant};

use anyhow::bail;
use ipc::{LiveState, StateSubscriber};

/// Print the latest state of `instance`, or say that no controller publishes it.
pub fn run(instance: &str) -> anyhow::Result<()> {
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
    let Some(s) = latest else {
        bail!("no controller publishes on instance {instance:?} (is `tbm run` running?)");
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
