//! Diagnostics: geometry, a settle + ramp trial, the validation table and the real-time factor.
use sim_plant::physics::{Plant, PlantParams, validation};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let p = match args.iter().position(|a| a == "--toml") {
        Some(i) => match PlantParams::from_toml_str(&args[i + 1]) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                return;
            }
        },
        None => PlantParams::default(),
    };
    let plant = match Plant::new(p.clone()) {
        Ok(pl) => pl,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    println!(
        "facet distances mm: {:?}",
        plant.facet_distances_m().map(|d| d * 1e3)
    );
    println!(
        "facet shifts mm: {:?}",
        plant.facet_shift_m().map(|d| d * 1e3)
    );
    println!("machine: {:?}", plant.machine_geometry());
    println!(
        "initial phi_B {:.2} phi_S {:.2}",
        plant.outputs().angle_b_deg,
        plant.outputs().angle_s_deg
    );
    println!("energy drift: {:?}", validation::energy_drift(&p));
    println!("joint angles deg: {:?}", plant.joint_angles_deg());
    let t0 = Instant::now();
    let trial = match validation::ramp_trial(&p) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "7 s trial in {:.1} ms wall: real-time factor {:.0}",
        wall * 1e3,
        7.0 / wall
    );
    for (i, o) in trial.samples.iter().enumerate() {
        if i % 25 == 0 {
            println!(
                "t {:5.2} MA {:6.2} phiAS {:6.2} phiS {:6.2} lumb {:7.2} l45 {:6.2} M45 {:6.2} [mtu {:5.2} lig {:5.2} ivd {:5.2} fac {:5.2}] Fc {:6.1} ssl {:5.3} {:5.1}",
                o.time_s,
                o.torque_a_nm,
                o.angle_as_deg,
                o.angle_s_deg,
                o.lumbar_angle_deg,
                o.l45_angle_deg,
                o.l45_torque_nm,
                o.l45_torque_mtu_nm,
                o.l45_torque_ligament_nm,
                o.l45_torque_ivd_nm,
                o.l45_torque_facet_nm,
                o.l45_ivd_compression_n,
                o.l45_ligaments[4].strain,
                o.l45_ligaments[4].force_n
            );
        }
    }
    if std::env::args().any(|a| a == "--rows") {
        for r in validation::run_with(&p) {
            println!(
                "{:3} {:55} paper {:8.3} model {:>9} [{:.3}, {:.3}] {:?} {}",
                r.id,
                r.quantity,
                r.paper,
                r.model.map(|v| format!("{v:.3}")).unwrap_or("-".into()),
                r.lower,
                r.upper,
                r.status,
                r.note
            );
        }
    }
}
