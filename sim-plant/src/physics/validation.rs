//! The paper's numbers as a validation table (issue 3): each row is a paper value, the model's
//! value, the tolerance band and whether the model is inside it.

use super::model::{DriveCommand, DriveCommands, DriveMode, LIGAMENT_GROUPS, Plant, PlantOutputs};
use super::params::PlantParams;

/// Sample period of the recorded trial, s (the machine's 50 Hz, sect. 2.3.1).
pub use protocols::sample::SAMPLE_PERIOD_S;
/// Settling time with M_A = 0, s (sect. 2.5.12).
pub const SETTLE_S: f64 = 2.0;
/// Duration of the torque ramp, s (sect. 2.5.12).
pub const RAMP_S: f64 = 5.0;
/// Ramp rate of M_A, N m/s (sect. 2.5.12).
pub const RAMP_RATE_NM_S: f64 = 6.0;
/// Duration of the energy test, s (issue 3, row 6).
pub const ENERGY_TEST_S: f64 = 10.0;
/// Lumbar angle at which the flexed IVD compression is read, deg (sect. 4.5).
pub const FLEXED_PHI_DEG: f64 = -2.0;

/// Neutral lumbar angle, deg (sect. 2.5.3, table 4).
pub const PAPER_NEUTRAL_PHI_DEG: f64 = -25.6;
/// Zero-torque angle phi_M0 of the model, deg (table 10 right, NET).
pub const PAPER_PHI_M0_DEG: f64 = -23.3;
/// k_TP+5 of the model, N m/deg (table 10 right, NET).
pub const PAPER_K_TP_PLUS5: f64 = 1.19;
/// k_TP+15 of the model, N m/deg (table 10 right, NET).
pub const PAPER_K_TP_PLUS15: f64 = 1.57;
/// Mean angular velocity during the ramp, deg/s (sect. 2.5.12).
pub const PAPER_RAMP_VELOCITY_DEG_S: f64 = 9.0;
/// delta phi_AS over the ramp, deg (sect. 2.5.12).
pub const PAPER_DELTA_PHI_AS_DEG: f64 = 45.0;
/// L4/5 IVD compression lying at rest, N (sect. 4.5).
pub const PAPER_REST_COMPRESSION_N: f64 = 50.0;
/// L4/5 IVD compression at phi = -2 deg, N (sect. 4.5).
pub const PAPER_FLEXED_COMPRESSION_N: f64 = 500.0;
/// Largest SSL strain in the simulated flexion (sect. 4.1, fig. 9).
pub const PAPER_SSL_STRAIN: f64 = 0.14;

/// Outcome of one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowStatus {
    /// Model value inside the band.
    Pass,
    /// Model value outside the band (or not computable).
    Fail,
    /// Cannot be judged yet (a dependency is missing).
    Pending,
}

/// One row of the validation table.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationRow {
    /// Short id, e.g. "2b".
    pub id: &'static str,
    /// What is compared.
    pub quantity: &'static str,
    /// Unit of paper, model and band.
    pub unit: &'static str,
    /// The paper's value.
    pub paper: f64,
    /// The model's value (None when it could not be computed).
    pub model: Option<f64>,
    /// Lower end of the accepted band.
    pub lower: f64,
    /// Upper end of the accepted band.
    pub upper: f64,
    /// Pass, fail or pending.
    pub status: RowStatus,
    /// Remarks (how it was computed, why it is pending).
    pub note: String,
}

impl ValidationRow {
    fn judged(
        id: &'static str,
        quantity: &'static str,
        unit: &'static str,
        paper: f64,
        model: Option<f64>,
        band: (f64, f64),
        note: String,
    ) -> Self {
        let status = match model {
            Some(v) if v >= band.0 && v <= band.1 => RowStatus::Pass,
            _ => RowStatus::Fail,
        };
        Self {
            id,
            quantity,
            unit,
            paper,
            model,
            lower: band.0,
            upper: band.1,
            status,
            note,
        }
    }
}

/// The recorded samples of the settle + ramp trial.
#[derive(Debug, Clone, Default)]
pub struct RampTrial {
    /// All outputs at 50 Hz from t = 0 to 7 s.
    pub samples: Vec<PlantOutputs>,
    /// Index of the first ramp sample (t = 2 s).
    pub ramp_start: usize,
    /// Order in which the L4/5 ligament groups first passed their F_B point (group indices).
    pub fb_order: Vec<usize>,
    /// The ramp continued at the same rate after 7 s until the lumbar angle passes
    /// [`FLEXED_PHI_DEG`] (at most to [`EXTENSION_MAX_TORQUE_NM`]): only for row 4b.
    pub extension: Vec<PlantOutputs>,
}

/// Largest M_A of the ramp continuation used for row 4b, N m (below the machine's 80 N m).
pub const EXTENSION_MAX_TORQUE_NM: f64 = 60.0;

/// Run the paper's trial (sect. 2.5.12): 2 s with M_A = 0, then M_A from 0 to 30 N m at 6 N m/s.
/// Drive B holds its initial angle.
pub fn ramp_trial(params: &PlantParams) -> Result<RampTrial, super::ParamsError> {
    let mut plant = Plant::new(params.clone())?;
    let phi_b = plant.outputs().angle_b_deg;
    let hold_b = DriveCommand {
        mode: DriveMode::Position { angle_deg: phi_b },
        max_torque_nm: 80.0,
    };
    let n_settle = (SETTLE_S / SAMPLE_PERIOD_S).round() as usize;
    let n_ramp = (RAMP_S / SAMPLE_PERIOD_S).round() as usize;
    let mut trial = RampTrial {
        samples: Vec::with_capacity(n_settle + n_ramp + 1),
        ..RampTrial::default()
    };
    trial.samples.push(*plant.outputs());
    let mut reached = [false; 5];
    for i in 0..(n_settle + n_ramp) {
        // Torque at the middle of the coming period (the ramp is linear).
        let t_mid = (i as f64 + 0.5) * SAMPLE_PERIOD_S;
        let torque_nm = if t_mid > SETTLE_S {
            RAMP_RATE_NM_S * (t_mid - SETTLE_S)
        } else {
            0.0
        };
        let cmd = DriveCommands {
            a: DriveCommand {
                mode: DriveMode::Torque { torque_nm },
                max_torque_nm: 80.0,
            },
            b: hold_b,
        };
        let o = *plant.step(&cmd, SAMPLE_PERIOD_S);
        if i + 1 == n_settle {
            trial.ramp_start = trial.samples.len();
        }
        for (g, r) in reached.iter_mut().enumerate() {
            if !*r && o.l45_ligaments[g].max_force_over_fb >= 1.0 {
                *r = true;
                trial.fb_order.push(g);
            }
        }
        trial.samples.push(o);
    }
    let mut i = n_settle + n_ramp;
    while plant.outputs().lumbar_angle_deg < FLEXED_PHI_DEG + 0.5 {
        let t_mid = (i as f64 + 0.5) * SAMPLE_PERIOD_S;
        let torque_nm = RAMP_RATE_NM_S * (t_mid - SETTLE_S);
        if torque_nm > EXTENSION_MAX_TORQUE_NM {
            break;
        }
        let cmd = DriveCommands {
            a: DriveCommand {
                mode: DriveMode::Torque { torque_nm },
                max_torque_nm: 80.0,
            },
            b: hold_b,
        };
        trial.extension.push(*plant.step(&cmd, SAMPLE_PERIOD_S));
        i += 1;
    }
    Ok(trial)
}

/// Relative energy drift over [`ENERGY_TEST_S`] with damping and friction off and both drives
/// free, starting from the initial condition with the lever turning at 30 deg/s:
/// max |E(t) - E(0)| / E(0).
pub fn energy_drift(params: &PlantParams) -> Result<f64, super::ParamsError> {
    let mut p = params.clone();
    p.switches.damping = false;
    p.switches.friction = false;
    let mut plant = Plant::new(p)?;
    plant.set_machine_velocity_deg_s([30.0, 0.0, 0.0]);
    let e0 = plant.mechanical_energy_j();
    let cmd = DriveCommands {
        a: DriveCommand::FREE,
        b: DriveCommand::FREE,
    };
    let n = (ENERGY_TEST_S / SAMPLE_PERIOD_S).round() as usize;
    let mut worst: f64 = 0.0;
    for _ in 0..n {
        plant.step(&cmd, SAMPLE_PERIOD_S);
        let e = plant.mechanical_energy_j();
        worst = worst.max((e - e0).abs());
    }
    Ok(worst / e0)
}

fn interp_at_phi(
    samples: &[PlantOutputs],
    phi: f64,
    f: impl Fn(&PlantOutputs) -> f64,
) -> Option<f64> {
    for w in samples.windows(2) {
        let (a, b) = (w[0].lumbar_angle_deg, w[1].lumbar_angle_deg);
        if (a - phi) * (b - phi) <= 0.0 && a != b {
            let s = (phi - a) / (b - a);
            return Some(f(&w[0]) + s * (f(&w[1]) - f(&w[0])));
        }
    }
    None
}

/// The eq. (2) figures of the ramp's L4/5 characteristic: (k_TP+5, k_TP+15, phi_M0), from the fit
/// in `analysis`.
pub fn ramp_fit(trial: &RampTrial) -> Result<(f64, f64, Option<f64>), String> {
    let ramp = &trial.samples[trial.ramp_start..];
    let phi: Vec<f64> = ramp.iter().map(|o| o.lumbar_angle_deg).collect();
    let m: Vec<f64> = ramp.iter().map(|o| o.l45_torque_nm).collect();
    let fit = analysis::fit_branch(&phi, &m).map_err(|e| e.to_string())?;
    let fig = fit.figures();
    Ok((fig.k_tp_plus5, fig.k_tp_plus15, fig.phi_m0_deg.ok()))
}

/// Run every validation row on the default model.
pub fn run() -> Vec<ValidationRow> {
    run_with(&PlantParams::default())
}

/// Run every validation row on `params`.
pub fn run_with(params: &PlantParams) -> Vec<ValidationRow> {
    let mut rows = Vec::new();
    let trial = match ramp_trial(params) {
        Ok(t) => t,
        Err(e) => {
            rows.push(ValidationRow::judged(
                "0",
                "plant builds from the parameters",
                "",
                1.0,
                None,
                (1.0, 1.0),
                e.to_string(),
            ));
            return rows;
        }
    };
    let s = &trial.samples;
    let settle = &s[..=trial.ramp_start];
    let ramp = &s[trial.ramp_start..];
    let (min_phi, max_phi) = settle
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), o| {
            (lo.min(o.lumbar_angle_deg), hi.max(o.lumbar_angle_deg))
        });
    rows.push(ValidationRow::judged(
        "1a",
        "lumbar angle during 2 s settling, minimum",
        "deg",
        PAPER_NEUTRAL_PHI_DEG,
        Some(min_phi),
        (PAPER_NEUTRAL_PHI_DEG - 1.0, PAPER_PHI_M0_DEG + 1.0),
        "neutral -25.6, zero-torque -23.3 (table 10), +-1 deg".into(),
    ));
    rows.push(ValidationRow::judged(
        "1b",
        "lumbar angle during 2 s settling, maximum",
        "deg",
        PAPER_PHI_M0_DEG,
        Some(max_phi),
        (PAPER_NEUTRAL_PHI_DEG - 1.0, PAPER_PHI_M0_DEG + 1.0),
        "neutral -25.6, zero-torque -23.3 (table 10), +-1 deg".into(),
    ));
    let first = ramp[0];
    let last = ramp[ramp.len() - 1];
    let d_as = last.angle_as_deg - first.angle_as_deg;
    rows.push(ValidationRow::judged(
        "2a",
        "mean angular velocity of phi_AS during the ramp",
        "deg/s",
        PAPER_RAMP_VELOCITY_DEG_S,
        Some(d_as / RAMP_S),
        (6.0, 12.0),
        "sect. 2.5.12".into(),
    ));
    rows.push(ValidationRow::judged(
        "2b",
        "delta phi_AS over the ramp",
        "deg",
        PAPER_DELTA_PHI_AS_DEG,
        Some(d_as),
        (35.0, 55.0),
        format!(
            "sect. 2.5.12 (final phi_AS {:.1} deg, paper about 60)",
            last.angle_as_deg
        ),
    ));
    match ramp_fit(&trial) {
        Ok((k5, k15, m0)) => {
            rows.push(ValidationRow::judged(
                "3a",
                "k_TP+5 of the eq. (2) fit of M_L4/5(phi)",
                "N m/deg",
                PAPER_K_TP_PLUS5,
                Some(k5),
                (PAPER_K_TP_PLUS5 * 0.7, PAPER_K_TP_PLUS5 * 1.3),
                "table 10 right, +-30 %".into(),
            ));
            rows.push(ValidationRow::judged(
                "3b",
                "k_TP+15 of the eq. (2) fit",
                "N m/deg",
                PAPER_K_TP_PLUS15,
                Some(k15),
                (PAPER_K_TP_PLUS15 * 0.7, PAPER_K_TP_PLUS15 * 1.3),
                "table 10 right, +-30 %".into(),
            ));
            rows.push(ValidationRow::judged(
                "3c",
                "phi_M0 of the eq. (2) fit",
                "deg",
                PAPER_PHI_M0_DEG,
                m0,
                (PAPER_PHI_M0_DEG - 5.0, PAPER_PHI_M0_DEG + 5.0),
                "table 10 right, +-5 deg".into(),
            ));
        }
        Err(e) => {
            for (id, q, paper) in [
                (
                    "3a",
                    "k_TP+5 of the eq. (2) fit of M_L4/5(phi)",
                    PAPER_K_TP_PLUS5,
                ),
                ("3b", "k_TP+15 of the eq. (2) fit", PAPER_K_TP_PLUS15),
                ("3c", "phi_M0 of the eq. (2) fit", PAPER_PHI_M0_DEG),
            ] {
                rows.push(ValidationRow {
                    id,
                    quantity: q,
                    unit: "",
                    paper,
                    model: None,
                    lower: f64::NAN,
                    upper: f64::NAN,
                    status: RowStatus::Fail,
                    note: format!("fit failed: {e}"),
                });
            }
        }
    }
    let rest = s[trial.ramp_start].l45_ivd_compression_n;
    rows.push(ValidationRow::judged(
        "4a",
        "L4/5 IVD compression at rest (t = 2 s)",
        "N",
        PAPER_REST_COMPRESSION_N,
        Some(rest),
        (20.0, 120.0),
        format!(
            "sect. 4.5 (lumbar angle {:.1} deg)",
            s[trial.ramp_start].lumbar_angle_deg
        ),
    ));
    let in_ramp = interp_at_phi(ramp, FLEXED_PHI_DEG, |o| o.l45_ivd_compression_n);
    let mut continued: Vec<PlantOutputs> = vec![last];
    continued.extend_from_slice(&trial.extension);
    let flexed =
        in_ramp.or_else(|| interp_at_phi(&continued, FLEXED_PHI_DEG, |o| o.l45_ivd_compression_n));
    let m_a_at = interp_at_phi(&continued, FLEXED_PHI_DEG, |o| o.torque_a_nm);
    rows.push(ValidationRow::judged(
        "4b",
        "L4/5 IVD compression at phi = -2 deg",
        "N",
        PAPER_FLEXED_COMPRESSION_N,
        flexed,
        (300.0, 700.0),
        match (in_ramp, flexed) {
            (Some(_), _) => "sect. 4.5, interpolated in the 30 N m ramp".into(),
            (None, Some(_)) => format!(
                "sect. 4.5; the 30 N m ramp ends at phi = {:.1} deg, read in its continuation at M_A = {:.1} N m",
                last.lumbar_angle_deg,
                m_a_at.unwrap_or(f64::NAN)
            ),
            (None, None) => format!("phi = -2 deg not reached up to M_A = {EXTENSION_MAX_TORQUE_NM} N m"),
        },
    ));
    rows.push(ValidationRow::judged(
        "5a",
        "SSL strain at the end of the ramp",
        "",
        PAPER_SSL_STRAIN,
        Some(last.l45_ligaments[4].strain),
        (0.10, 0.20),
        "sect. 4.1 / fig. 9".into(),
    ));
    let ssl_rank = trial
        .fb_order
        .iter()
        .position(|&g| g == 4)
        .map(|r| (r + 1) as f64);
    let order: Vec<&str> = trial.fb_order.iter().map(|&g| LIGAMENT_GROUPS[g]).collect();
    rows.push(ValidationRow::judged(
        "5b",
        "rank of the SSL among ligaments reaching F_B",
        "",
        1.0,
        ssl_rank,
        (1.0, 1.0),
        format!("fig. 7; order {order:?}"),
    ));
    let drift = energy_drift(params).ok();
    rows.push(ValidationRow::judged(
        "6",
        "mechanical energy drift, no damping/friction, drives free, 10 s",
        "",
        0.0,
        drift,
        (-0.01, 0.01),
        "max |E - E0| / E0".into(),
    ));
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::OnceLock;

    fn rows() -> &'static [ValidationRow] {
        static ROWS: OnceLock<Vec<ValidationRow>> = OnceLock::new();
        ROWS.get_or_init(run)
    }

    fn check(id: &str) {
        let r = rows().iter().find(|r| r.id == id).expect("row exists");
        assert_eq!(r.status, RowStatus::Pass, "{r:?}");
    }

    #[test]
    fn row_1a_settling_min() {
        check("1a");
    }
    #[test]
    fn row_1b_settling_max() {
        check("1b");
    }
    #[test]
    fn row_2a_ramp_velocity() {
        check("2a");
    }
    #[test]
    fn row_2b_ramp_delta_phi_as() {
        check("2b");
    }
    #[test]
    fn row_3a_k_tp_plus5() {
        check("3a");
    }
    #[test]
    fn row_3b_k_tp_plus15() {
        check("3b");
    }
    #[test]
    fn row_3c_phi_m0() {
        check("3c");
    }
    #[test]
    fn row_4a_ivd_rest() {
        check("4a");
    }
    #[test]
    fn row_4b_ivd_flexed() {
        check("4b");
    }
    #[test]
    fn row_5a_ssl_strain() {
        check("5a");
    }
    #[test]
    fn row_5b_ssl_first() {
        check("5b");
    }
    #[test]
    fn row_6_energy() {
        check("6");
    }
}
