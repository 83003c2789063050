//! The plots of `tbm analyze --plots DIR`, each as SVG and PNG: the characteristic as the paper's
//! fig. 4 draws it (M against phi: the fitted samples as dots and each branch's eq. (2) curve,
//! flexion black and extension grey, the parameters in the upper left corner, the trial's number
//! in the lower right) and the time series (torque and angle against time).
//!
//! PNG text is drawn with a bundled font (DejaVu Sans, `assets/fonts`, Bitstream Vera licence) so
//! no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use crate::{
    branches::BranchKind,
    characteristic::{AnalysisOptions, AngleSource, TorqueSource, TrialAnalysis, smooth_by_branch},
    report::angle_label,
    stats::quantiles::median,
    trial::Samples,
};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Plot size, pixels (PNG) and user units (SVG).
const SIZE: (u32, u32) = (1000, 700);
/// Points evaluated along each fitted curve.
const CURVE_POINTS: usize = 200;

/// Fig. 4's shades: flexion black, extension grey.
const FLEXION: RGBColor = RGBColor(0x00, 0x00, 0x00);
const EXTENSION: RGBColor = RGBColor(0x99, 0x99, 0x99);

fn colour(k: BranchKind) -> RGBColor {
    match k {
        BranchKind::Flexion => FLEXION,
        BranchKind::Extension => EXTENSION,
    }
}

/// What the plots draw, prepared once for both formats.
struct PlotData<'a> {
    title: String,
    angle_axis: &'static str,
    torque_axis: &'static str,
    t_s: &'a [f64],
    phi_raw: &'a [f64],
    torque_raw: &'a [f64],
    phi: Vec<f64>,
    torque: Vec<f64>,
    analysis: &'a TrialAnalysis,
    /// Fig. 4's lower right corner: the trial's number among the subject's trials.
    trial_caption: String,
}

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    Some((lo - pad, hi + pad))
}

/// Why a plot was not written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The font compiled into the program is not a TrueType font plotters can use.
    #[error("the bundled font does not load")]
    Font,
    /// Drawing or writing one file failed (a full disk, a folder that cannot be written).
    #[error("cannot write the plot {}: {message}", path.display())]
    Write {
        /// The file being written.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
}

/// A drawing backend's error, as text, until the file it belongs to is known.
struct DrawError(String);

fn err<E: std::fmt::Display>(e: E) -> DrawError {
    DrawError(e.to_string())
}

/// The two plots of a trial; each is written as SVG and as PNG.
#[derive(Clone, Copy)]
enum Plot {
    Characteristic,
    Time,
}

impl Plot {
    fn stem(self) -> &'static str {
        match self {
            Self::Characteristic => "characteristic",
            Self::Time => "time",
        }
    }

    fn draw<DB: DrawingBackend>(
        self,
        root: DrawingArea<DB, Shift>,
        d: &PlotData<'_>,
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        match self {
            Self::Characteristic => draw_characteristic(root, d),
            Self::Time => draw_time(root, d),
        }
    }

    /// Writes `<name>-<stem>.svg` and `.png` into `dir`.
    fn write(self, dir: &Path, name: &str, d: &PlotData<'_>) -> Result<[PathBuf; 2], PlotError> {
        let svg = dir.join(format!("{name}-{}.svg", self.stem()));
        let png = dir.join(format!("{name}-{}.png", self.stem()));
        let failed = |path: &Path, DrawError(message)| PlotError::Write {
            path: path.to_path_buf(),
            message,
        };
        self.draw(SVGBackend::new(&svg, SIZE).into_drawing_area(), d)
            .map_err(|e| failed(&svg, e))?;
        self.draw(BitMapBackend::new(&png, SIZE).into_drawing_area(), d)
            .map_err(|e| failed(&png, e))?;
        Ok([svg, png])
    }
}

/// The fitted parameters of fig. 4's upper left corner, `[flexion]/[extension]`: the medians over
/// each kind's accepted branches (a one-cycle trial gives its two fits), and how many there are.
fn parameter_lines(analysis: &TrialAnalysis) -> Vec<String> {
    let values = |kind: BranchKind, q: fn(&crate::fit::Eq2Fit) -> f64| -> Vec<f64> {
        analysis
            .branches
            .iter()
            .filter(|b| b.branch.kind == kind)
            .filter_map(|b| b.accepted())
            .map(|f| q(&f.fit))
            .collect()
    };
    let pair = |q: fn(&crate::fit::Eq2Fit) -> f64, precision: usize| {
        let side =
            |kind| median(&values(kind, q)).map_or("-".to_string(), |v| format!("{v:.precision$}"));
        format!(
            "{}/{}",
            side(BranchKind::Flexion),
            side(BranchKind::Extension)
        )
    };
    let count = |kind| values(kind, |f| f.c).len();
    let total = |kind| {
        analysis
            .branches
            .iter()
            .filter(|b| b.branch.kind == kind)
            .count()
    };
    vec![
        format!(
            "[flexion]/[extension], median of {}/{} and {}/{} accepted",
            count(BranchKind::Flexion),
            total(BranchKind::Flexion),
            count(BranchKind::Extension),
            total(BranchKind::Extension)
        ),
        format!("C = {} N m deg^-nu", pair(|f| f.c, 4)),
        format!("phi_TP = {} deg", pair(|f| f.phi_tp_deg, 2)),
        format!("nu = {}", pair(|f| f.nu, 3)),
        format!("k_TP = {} N m/deg", pair(|f| f.k_tp, 4)),
        format!("M_TP = {} N m", pair(|f| f.m_tp_nm, 3)),
        format!("R = {} N m", pair(|f| f.residual_median_nm, 3)),
    ]
}

/// Fig. 4 as the paper draws it: the samples that were fitted as dots, flexion black and
/// extension grey; each fitted eq. (2) curve as a thin line of the same shade over the branch's
/// measured range (dashed when the branch is not accepted); the fitted parameters
/// `[flexion]/[extension]` in the upper left corner and the trial's number among the subject's
/// trials in the lower right. The torque axis reads `M_L4/5` when eq. (1) was applied, else `M_A`.
fn draw_characteristic<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    d: &PlotData<'_>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let rows: Vec<usize> = d
        .analysis
        .branches
        .iter()
        .flat_map(|b| b.branch.rows.clone())
        .filter(|&i| i < d.phi.len().min(d.torque.len()))
        .collect();
    let (x0, x1) = range(rows.iter().map(|&i| d.phi[i])).unwrap_or((-1.0, 1.0));
    let (y0, y1) = range(rows.iter().map(|&i| d.torque[i])).unwrap_or((-1.0, 1.0));
    // Head room for the parameter block in the upper left corner.
    let y1 = y1 + 0.45 * (y1 - y0);
    let mut chart = ChartBuilder::on(&root)
        .caption(&d.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(format!("{} [deg]", d.angle_axis))
        .y_desc(format!("{} [N m]", d.torque_axis))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    for b in &d.analysis.branches {
        let c = colour(b.branch.kind);
        let end = b.branch.rows.end.min(d.phi.len()).min(d.torque.len());
        let start = b.branch.rows.start.min(end);
        chart
            .draw_series(
                (start..end)
                    .map(|i| (d.phi[i], d.torque[i]))
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|p| Circle::new(p, 2, c.mix(0.8).filled())),
            )
            .map_err(err)?;
    }
    for b in &d.analysis.branches {
        let Ok(f) = &b.outcome else { continue };
        let fit = &f.fit;
        let c = colour(b.branch.kind);
        let (lo, hi) = (fit.phi_min_deg, fit.phi_max_deg);
        let curve = (0..=CURVE_POINTS).map(|k| {
            let phi = lo + (hi - lo) * k as f64 / CURVE_POINTS as f64;
            (phi, fit.eval(phi))
        });
        if fit.accepted {
            chart
                .draw_series(LineSeries::new(curve, c.stroke_width(1)))
                .map_err(err)?;
        } else {
            chart
                .draw_series(DashedLineSeries::new(curve, 8, 4, c.stroke_width(1)))
                .map_err(err)?;
        }
    }
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let (px0, px1, py0, py1) = (xr.start, xr.end, yr.start, yr.end);
    let text = |size| ("sans-serif", size).into_font();
    for (i, line) in parameter_lines(d.analysis).iter().enumerate() {
        root.draw(&Text::new(
            line.clone(),
            (px0 + 10, py0 + 8 + 20 * i as i32),
            text(16),
        ))
        .map_err(err)?;
    }
    root.draw(&Text::new(
        d.trial_caption.clone(),
        (px1 - 10, py1 - 10),
        TextStyle::from(text(16)).pos(Pos::new(HPos::Right, VPos::Bottom)),
    ))
    .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

fn draw_time<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    d: &PlotData<'_>,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&d.title, ("sans-serif", 24)).map_err(err)?;
    let (upper, lower) = root.split_vertically(SIZE.1 / 2 - 20);
    let (t0, t1) = range(d.t_s.iter().copied()).unwrap_or((0.0, 1.0));
    for (area, values, desc, c) in [
        (upper, d.torque_raw, d.torque_axis, FLEXION),
        (lower, d.phi_raw, d.angle_axis, EXTENSION),
    ] {
        let (y0, y1) = range(values.iter().copied()).unwrap_or((-1.0, 1.0));
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(err)?;
        let unit = if desc == d.angle_axis { "deg" } else { "N m" };
        let y_desc = format!("{desc} [{unit}]");
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(y_desc)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(err)?;
        // A gap (NaN) breaks the line instead of joining across it.
        let mut run = Vec::new();
        for (t, v) in d.t_s.iter().zip(values) {
            if t.is_finite() && v.is_finite() {
                run.push((*t, *v));
            } else if !run.is_empty() {
                chart
                    .draw_series(LineSeries::new(std::mem::take(&mut run), c.stroke_width(1)))
                    .map_err(err)?;
            }
        }
        chart
            .draw_series(LineSeries::new(run, c.stroke_width(1)))
            .map_err(err)?;
    }
    Ok(())
}

/// Which of its subject's trials a plotted trial is (fig. 4's lower right corner: `n_t` and the
/// count of the subject's trials).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialNumber {
    /// 1-based number of this trial among the subject's.
    pub n_t: usize,
    /// How many trials of the subject are analysed.
    pub of: usize,
}

/// Write `NAME-characteristic.{svg,png}` and `NAME-time.{svg,png}` into `dir`; returns the paths.
pub fn write_trial(
    dir: &Path,
    name: &str,
    number: TrialNumber,
    samples: &Samples,
    torque_nm: &[f64],
    analysis: &TrialAnalysis,
    options: &AnalysisOptions,
) -> Result<Vec<PathBuf>, PlotError> {
    let mut font_failed = false;
    REGISTER.call_once(|| {
        font_failed =
            plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err();
    });
    if font_failed {
        return Err(PlotError::Font);
    }
    let phi_raw = match analysis.angle {
        AngleSource::Lumbar => &samples.lumbar_deg,
        AngleSource::MachineA => &samples.angle_a_deg,
    };
    let branches: Vec<_> = analysis.branches.iter().map(|b| b.branch.clone()).collect();
    let data = PlotData {
        title: format!("{name}: {}", angle_label(analysis.angle)),
        angle_axis: match analysis.angle {
            AngleSource::Lumbar => "phi (lumbar)",
            AngleSource::MachineA => "phi_A",
        },
        torque_axis: match analysis.torque {
            TorqueSource::MachineA => "M_A",
            TorqueSource::JointL45 => "M_L4/5",
        },
        t_s: &samples.t_s,
        phi_raw,
        torque_raw: torque_nm,
        phi: smooth_by_branch(phi_raw, &branches, options.angle_window),
        torque: smooth_by_branch(torque_nm, &branches, options.torque_window),
        analysis,
        trial_caption: format!("n_t = {} of {} ({name})", number.n_t, number.of),
    };
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    let mut out = Vec::new();
    for plot in [Plot::Characteristic, Plot::Time] {
        out.extend(plot.write(dir, &safe, &data)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::characteristic::analyze;
    use crate::synthetic::bench_trial_csv;
    use crate::trial::read_samples;

    #[test]
    fn a_trial_is_drawn_as_fig_4_in_svg_and_png() {
        let samples = read_samples(bench_trial_csv().as_bytes()).unwrap();
        let options = AnalysisOptions::default();
        let analysis = analyze(&samples, &options);
        let dir = std::env::temp_dir().join(format!("tbm-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let written = write_trial(
            &dir,
            "s01 trial",
            TrialNumber { n_t: 2, of: 3 },
            &samples,
            &samples.torque_a_nm,
            &analysis,
            &options,
        )
        .unwrap();
        assert_eq!(written.len(), 4);
        let svg = std::fs::read_to_string(dir.join("s01_trial-characteristic.svg")).unwrap();
        assert!(
            svg.contains("n_t = 2 of 3 (s01 trial)"),
            "the trial's number"
        );
        assert!(svg.contains("[flexion]/[extension], median of 20/20 and 20/20 accepted"));
        assert!(svg.contains("M_A [N m]"), "M_A without eq. (1)");
        assert!(
            svg.matches("<circle").count() >= 8000,
            "a dot per fitted sample"
        );
        if std::env::var_os("TBM_KEEP_PLOTS").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}
