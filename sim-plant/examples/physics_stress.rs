//! Stress run: torque ramp to a high M_A (default 80 N m) and hold; prints the state every 0.5 s.
//! `cargo run -p sim-plant --release --example physics_stress -- [max_torque_nm] [toml]`.
use sim_plant::physics::{DriveCommand, DriveCommands, DriveMode, Plant, PlantParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let max: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(80.0);
    let p = match args.get(2) {
        Some(t) => match PlantParams::from_toml_str(t) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                return;
            }
        },
        None => PlantParams::default(),
    };
    let mut plant = match Plant::new(p) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    let b = DriveCommand {
        mode: DriveMode::Position {
            angle_deg: plant.outputs().angle_b_deg,
        },
        max_torque_nm: 80.0,
    };
    for i in 0..400 {
        let tq = (20.0 * i as f64 * 0.02).min(max);
        let a = DriveCommand {
            mode: DriveMode::Torque { torque_nm: tq },
            max_torque_nm: 80.0,
        };
        let o = *plant.step(&DriveCommands { a, b }, 0.02);
        if i % 25 == 0 || !o.lumbar_angle_deg.is_finite() {
            println!(
                "t {:.2} MA {:5.1} phiAS {:6.1} lumb {:6.1} joints {:?} Fc {:7.1} M45 {:6.1} fac {:6.1}",
                o.time_s,
                o.torque_a_nm,
                o.angle_as_deg,
                o.lumbar_angle_deg,
                plant.joint_angles_deg().map(|a| (a * 10.0).round() / 10.0),
                o.l45_ivd_compression_n,
                o.l45_torque_nm,
                o.l45_torque_facet_nm
            );
        }
        if !o.lumbar_angle_deg.is_finite() {
            break;
        }
    }
}
