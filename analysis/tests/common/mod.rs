//! Running GNU Octave's `lsqcurvefit` (optim package) on branches: the independent reference of the
//! analysis tests. The script is `analysis/octave/eq2_lsqcurvefit.m` (sect. 2.4.1's procedure).
//! Each test crate that includes it uses part of it.
#![allow(dead_code)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One branch as Octave fitted it.
#[derive(Debug, Clone)]
pub struct OctaveFit {
    /// `C, phi_TP, nu, k_TP, M_TP`.
    pub p: [f64; 5],
    /// Summed squared residual, N² m².
    pub sum_sq: f64,
    /// `lsqcurvefit`'s exit flag was positive.
    pub converged: bool,
    /// The widened second run was made.
    pub second_run: bool,
}

/// Octave's fits and its time per fit of the timing branch (start-up excluded).
pub struct OctaveRun {
    /// One fit per input branch, in order.
    pub fits: Vec<OctaveFit>,
    /// Seconds per fit of the timing branch.
    pub s_per_fit: f64,
}

/// Whether `octave-cli` with `lsqcurvefit` is usable; with `TBM_REQUIRE_OCTAVE` set (CI) a missing
/// Octave fails the test instead.
pub fn octave_ready() -> bool {
    octave_has("optim", "lsqcurvefit")
}

/// Whether Octave's signal package (`sgolayfilt`) is usable too; required like Octave itself.
pub fn signal_ready() -> bool {
    octave_has("signal", "sgolayfilt")
}

/// Whether `octave-cli` loads `package` and finds `function` in it; with `TBM_REQUIRE_OCTAVE` set
/// a missing one fails the test.
fn octave_has(package: &str, function: &str) -> bool {
    let ok = Command::new("octave-cli")
        .args(["-q", "--no-gui", "--norc", "--eval"])
        .arg(format!("pkg load {package}; exit(!exist('{function}'))"))
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok || std::env::var_os("TBM_REQUIRE_OCTAVE").is_none(),
        "octave-cli with the {package} package ({function}) is required here (TBM_REQUIRE_OCTAVE is set) but not usable"
    );
    ok
}

/// One of this crate's Octave scripts (`analysis/octave/NAME`).
fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("octave")
        .join(name)
}

/// The branches as Octave's input rows `branch_id,phi_deg,torque_nm`.
fn branches_csv(branches: &[(Vec<f64>, Vec<f64>)]) -> String {
    let mut text = String::new();
    for (id, (phi, m)) in branches.iter().enumerate() {
        for (x, y) in phi.iter().zip(m) {
            let _ = writeln!(text, "{id},{x:e},{y:e}");
        }
    }
    text
}

/// Run the Octave script `name` with `args`; panics with Octave's stderr when it fails.
fn run_octave(name: &str, args: &[&std::ffi::OsStr]) {
    let run = Command::new("octave-cli")
        .args(["-q", "--no-gui", "--norc"])
        .arg(script(name))
        .args(args)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "octave failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// Fits every `(phi_deg, torque_nm)` branch with Octave; branch `timing` is also fitted `reps`
/// times for the time per fit. `tag` names the scratch folder.
pub fn fit_with_octave(
    tag: &str,
    branches: &[(Vec<f64>, Vec<f64>)],
    timing: usize,
    reps: usize,
) -> OctaveRun {
    let dir = std::env::temp_dir().join(format!("tbm-octave-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (input, output) = (dir.join("in.csv"), dir.join("out.csv"));
    std::fs::write(&input, branches_csv(branches)).unwrap();
    let (timing, reps) = (timing.to_string(), reps.to_string());
    run_octave(
        "eq2_lsqcurvefit.m",
        &[
            input.as_os_str(),
            output.as_os_str(),
            timing.as_ref(),
            reps.as_ref(),
        ],
    );
    let out = std::fs::read_to_string(&output).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut fits = Vec::new();
    let mut s_per_fit = f64::NAN;
    for line in out.lines() {
        let f: Vec<f64> = line.split(',').map(|v| v.trim().parse().unwrap()).collect();
        if f[0] < 0.0 {
            s_per_fit = f[1];
        } else {
            fits.push(OctaveFit {
                p: [f[1], f[2], f[3], f[4], f[5]],
                sum_sq: f[6],
                converged: f[7] > 0.0,
                second_run: f[8] > 0.0,
            });
        }
    }
    assert_eq!(fits.len(), branches.len(), "one Octave fit per branch");
    OctaveRun { fits, s_per_fit }
}

/// Octave's `lsqcurvefit` started from `starts` (`C, phi_TP, nu, k_TP, M_TP` and whether the
/// widened second-run bounds apply), one run per branch (`analysis/octave/eq2_from_start.m`).
pub fn refit_with_octave_from(
    tag: &str,
    branches: &[(Vec<f64>, Vec<f64>)],
    starts: &[([f64; 5], bool)],
) -> Vec<OctaveFit> {
    let dir = std::env::temp_dir().join(format!("tbm-octave-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (input, start_file, output) = (
        dir.join("in.csv"),
        dir.join("starts.csv"),
        dir.join("out.csv"),
    );
    std::fs::write(&input, branches_csv(branches)).unwrap();
    let mut text = String::new();
    for (id, (p, second)) in starts.iter().enumerate() {
        let _ = writeln!(
            text,
            "{id},{:e},{:e},{:e},{:e},{:e},{}",
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            u8::from(*second)
        );
    }
    std::fs::write(&start_file, text).unwrap();
    run_octave(
        "eq2_from_start.m",
        &[
            input.as_os_str(),
            start_file.as_os_str(),
            output.as_os_str(),
        ],
    );
    let out = std::fs::read_to_string(&output).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let fits: Vec<OctaveFit> = out
        .lines()
        .map(|line| {
            let f: Vec<f64> = line.split(',').map(|v| v.trim().parse().unwrap()).collect();
            OctaveFit {
                p: [f[1], f[2], f[3], f[4], f[5]],
                sum_sq: f[6],
                converged: f[7] > 0.0,
                second_run: starts[f[0] as usize].1,
            }
        })
        .collect();
    assert_eq!(fits.len(), starts.len(), "one Octave run per start");
    fits
}

/// One branch of a trial as Octave analysed it.
#[derive(Debug, Clone)]
pub struct OctaveBranch {
    /// Its first row in the trial.
    pub first_row: usize,
    /// `C, phi_TP, nu, k_TP, M_TP`.
    pub p: [f64; 5],
    /// Summed squared residual on the smoothed data, N² m².
    pub sum_sq: f64,
    /// The widened second run was made.
    pub second_run: bool,
}

/// A whole trial as Octave analysed it (`analysis/octave/trial_end_to_end.m`).
pub struct OctaveTrial {
    /// Every branch in row order.
    pub branches: Vec<OctaveBranch>,
    /// `(row, phi, torque)` smoothed by `sgolayfilt`, for every row of a branch.
    pub smoothed: Vec<(usize, f64, f64)>,
    /// Seconds for the whole pass (split, smooth, fit), start-up and reading excluded.
    pub seconds: f64,
}

/// Runs the trial end to end in Octave: `rows` are `(cycle, phase code, phi_deg, torque_nm)` with
/// phase 1 flexion, 2 extension, 0 anything else.
pub fn trial_with_octave(rows: &[(u32, u8, f64, f64)]) -> OctaveTrial {
    let dir = std::env::temp_dir().join(format!("tbm-octave-trial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (input, fits, smooth) = (
        dir.join("in.csv"),
        dir.join("fits.csv"),
        dir.join("smooth.csv"),
    );
    let mut text = String::new();
    for (c, ph, phi, m) in rows {
        let _ = writeln!(text, "{c},{ph},{phi:e},{m:e}");
    }
    std::fs::write(&input, text).unwrap();
    run_octave(
        "trial_end_to_end.m",
        &[input.as_os_str(), fits.as_os_str(), smooth.as_os_str()],
    );
    let parse = |path: &Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
            .collect()
    };
    let mut branches = Vec::new();
    let mut seconds = f64::NAN;
    for f in parse(&fits) {
        if f[0] < 0.0 {
            seconds = f[1];
        } else {
            branches.push(OctaveBranch {
                first_row: f[1] as usize,
                p: [f[2], f[3], f[4], f[5], f[6]],
                sum_sq: f[7],
                second_run: f[9] > 0.0,
            });
        }
    }
    let smoothed = parse(&smooth)
        .into_iter()
        .map(|f| (f[0] as usize, f[1], f[2]))
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    OctaveTrial {
        branches,
        smoothed,
        seconds,
    }
}
