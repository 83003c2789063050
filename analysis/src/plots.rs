//! The plots of `tbm analyze --plots DIR`, each as SVG and PNG: the characteristic (M against phi,
//! every branch's smoothed data and its fitted eq. (2) curve, flexion and extension in two colours,
//! like the paper's fig. 4) and the time series (torque and angle against time).
//!
//! PNG text is drawn with a bundled font (DejaVu Sans, `assets/fonts`, Bitstream Vera licence) so
//! no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use crate::{
    branches::BranchKind,
    characteristic::{AnalysisOptions, AngleSource, TorqueSource, TrialAnalysis, smooth_by_branch},
    report::{angle_label, kind_word},
    trial::Samples,
};
use plotters::coord::Shift;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Plot size, pixels (PNG) and user units (SVG).
const SIZE: (u32, u32) = (1000, 700);
/// Points evaluated along each fitted curve.
const CURVE_POINTS: usize = 200;

const FLEXION: RGBColor = RGBColor(0x1f, 0x5f, 0xbf);
const EXTENSION: RGBColor = RGBColor(0xc8, 0x3a, 0x1e);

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
    let mut chart = ChartBuilder::on(&root)
        .caption(&d.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} [deg]", d.angle_axis))
        .y_desc(format!("{} [N m]", d.torque_axis))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    let mut labelled = [false; 4];
    for b in &d.analysis.branches {
        let kind = b.branch.kind;
        let c = colour(kind);
        let end = b.branch.rows.end.min(d.phi.len()).min(d.torque.len());
        let start = b.branch.rows.start.min(end);
        let points: Vec<(f64, f64)> = (start..end)
            .map(|i| (d.phi[i], d.torque[i]))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let slot = if kind == BranchKind::Flexion { 0 } else { 2 };
        let series = chart
            .draw_series(LineSeries::new(points, c.mix(0.35).stroke_width(1)))
            .map_err(err)?;
        if !labelled[slot] {
            labelled[slot] = true;
            series
                .label(format!("{} (smoothed data)", kind_word(kind)))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.mix(0.35)));
        }
        if let Ok(f) = &b.outcome {
            let fit = &f.fit;
            let (lo, hi) = (fit.phi_min_deg, fit.phi_max_deg);
            let curve = (0..=CURVE_POINTS).map(|k| {
                let phi = lo + (hi - lo) * k as f64 / CURVE_POINTS as f64;
                (phi, fit.eval(phi))
            });
            let style = if fit.accepted {
                c.stroke_width(2)
            } else {
                c.mix(0.6).stroke_width(1)
            };
            let series = chart
                .draw_series(DashedLineSeries::new(curve, 8, 4, style))
                .map_err(err)?;
            if !labelled[slot + 1] {
                labelled[slot + 1] = true;
                series
                    .label(format!("{} fit, eq. (2)", kind_word(kind)))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2))
                    });
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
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

/// Write `NAME-characteristic.{svg,png}` and `NAME-time.{svg,png}` into `dir`; returns the paths.
pub fn write_trial(
    dir: &Path,
    name: &str,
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
