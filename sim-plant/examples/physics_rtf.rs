//! Real-time factor of the default plant: the paper's 7 s trial (settle + torque ramp), best of 5.
//! Run with `cargo run -p sim-plant --release --example physics_rtf`.
use sim_plant::physics::{PlantParams, validation};
use std::time::Instant;

fn main() {
    let p = PlantParams::default();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        if let Err(e) = validation::ramp_trial(&p) {
            eprintln!("{e}");
            return;
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!(
        "7 s simulated in {:.1} ms wall (best of 5): real-time factor {:.0}",
        best * 1e3,
        7.0 / best
    );
}
