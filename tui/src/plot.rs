//! A character scatter plot: each series draws its own symbol, so branches are told apart
//! without colour (and snapshots read as text).

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::{Block, Widget};

/// One set of points drawn with one symbol.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// (x, y) points; non-finite ones are skipped.
    pub points: &'a [(f64, f64)],
    /// The symbol drawn at each point.
    pub symbol: char,
    /// Its style.
    pub style: Style,
}

/// A bordered scatter plot with the y range on the left and the x range below.
#[derive(Debug, Clone)]
pub struct Plot<'a> {
    /// The title on the border.
    pub title: String,
    /// Series, drawn in order (later ones on top).
    pub series: Vec<Series<'a>>,
    /// The x range; `None`: from the data.
    pub x_range: Option<(f64, f64)>,
    /// Labels under the x axis: (left, right).
    pub x_labels: Option<(String, String)>,
    /// The y range is at least this (always contains 0); `None`: from the data.
    pub y_min_span: Option<(f64, f64)>,
    /// What to say when there is nothing to draw.
    pub empty_text: &'a str,
    /// Tick labels between the ends of both axes (a chart with room for them).
    pub ticks: bool,
    /// A point drawn last, on top of every series (the current sample).
    pub marker: Option<(f64, f64, char, Style)>,
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `v` mapped from `[lo, hi]` to `0..=n-1` (None outside).
fn cell(v: f64, lo: f64, hi: f64, n: u16) -> Option<u16> {
    if n == 0 || !v.is_finite() || v < lo || v > hi {
        return None;
    }
    let span = hi - lo;
    let f = if span > 0.0 { (v - lo) / span } else { 0.5 };
    let i = (f * f64::from(n - 1)).round();
    if i.is_finite() && i >= 0.0 && i <= f64::from(n - 1) {
        Some(i as u16)
    } else {
        None
    }
}

/// A short number for an axis label.
pub fn axis_label(v: f64) -> String {
    if !v.is_finite() {
        return "?".into();
    }
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

fn put(buf: &mut Buffer, x: u16, y: u16, s: &str, style: Style, right: u16) {
    let mut col = x;
    for ch in s.chars() {
        if col >= right {
            break;
        }
        if let Some(c) = buf.cell_mut((col, y)) {
            c.set_char(ch).set_style(style);
        }
        col = col.saturating_add(1);
    }
}

impl Widget for Plot<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let area = area.intersection(buf.area);
        let block = Block::bordered().title(self.title.clone());
        let inner = block.inner(area);
        block.render(area, buf);
        if inner.width < 10 || inner.height < 3 {
            return;
        }
        let all = || self.series.iter().flat_map(|s| s.points.iter());
        let x_range = self
            .x_range
            .or_else(|| finite_range(all().filter(|p| p.1.is_finite()).map(|p| p.0)));
        let y_data = finite_range(all().filter(|p| p.0.is_finite()).map(|p| p.1));
        let right = inner.x + inner.width;
        let (Some((x0, x1)), Some((mut y0, mut y1))) = (x_range, y_data) else {
            put(
                buf,
                inner.x + 1,
                inner.y + inner.height / 2,
                self.empty_text,
                Style::new(),
                right,
            );
            return;
        };
        if let Some((lo, hi)) = self.y_min_span {
            y0 = y0.min(lo);
            y1 = y1.max(hi);
        }
        y0 = y0.min(0.0);
        y1 = y1.max(0.0);
        if y1 - y0 < 1e-9 {
            y1 = y0 + 1.0;
        }
        let label_w: u16 = 6;
        let plot = Rect {
            x: inner.x + label_w,
            y: inner.y,
            width: inner.width - label_w,
            height: inner.height - 1,
        };
        put(buf, inner.x, plot.y, &axis_label(y1), Style::new(), plot.x);
        put(
            buf,
            inner.x,
            plot.y + plot.height - 1,
            &axis_label(y0),
            Style::new(),
            plot.x,
        );
        for row in 0..plot.height {
            put(buf, plot.x - 1, plot.y + row, "|", Style::new(), plot.x);
        }
        if let Some(zero) = cell(0.0, y0, y1, plot.height) {
            let y = plot.y + plot.height - 1 - zero;
            for col in 0..plot.width {
                put(buf, plot.x + col, y, "-", Style::new(), right);
            }
        }
        let (left, right_label) = self
            .x_labels
            .clone()
            .unwrap_or_else(|| (axis_label(x0), axis_label(x1)));
        let bottom = inner.y + inner.height - 1;
        put(buf, plot.x, bottom, &left, Style::new(), right);
        let rl = right_label.chars().count() as u16;
        put(
            buf,
            right.saturating_sub(rl).max(plot.x),
            bottom,
            &right_label,
            Style::new(),
            right,
        );
        if self.ticks {
            // y: a label every 4 rows or so, its row marked on the axis.
            let n_y = (plot.height / 4).max(1);
            for k in 1..n_y {
                let row =
                    (f64::from(k) * f64::from(plot.height - 1) / f64::from(n_y)).round() as u16;
                let v = y1 - (y1 - y0) * f64::from(row) / f64::from(plot.height - 1).max(1.0);
                put(
                    buf,
                    inner.x,
                    plot.y + row,
                    &axis_label(v),
                    Style::new(),
                    plot.x - 1,
                );
                put(buf, plot.x - 1, plot.y + row, "+", Style::new(), plot.x);
            }
            // x: a label every 12 columns or so, clear of the end labels.
            let n_x = (plot.width / 12).max(1);
            let left_end = plot.x + left.chars().count() as u16 + 1;
            let right_start = right.saturating_sub(rl + 1);
            for k in 1..n_x {
                let col =
                    (f64::from(k) * f64::from(plot.width - 1) / f64::from(n_x)).round() as u16;
                let v = x0 + (x1 - x0) * f64::from(col) / f64::from(plot.width - 1).max(1.0);
                let label = axis_label(v);
                let w = label.chars().count() as u16;
                let at = (plot.x + col).saturating_sub(w / 2);
                if at > left_end && at + w < right_start {
                    put(buf, at, bottom, &label, Style::new(), right);
                }
            }
        }
        // One symbol at the data point (x, y), if it falls inside the plot.
        let point = |buf: &mut Buffer, (x, y): (f64, f64), symbol: char, style: Style| {
            if let (Some(cx), Some(cy)) =
                (cell(x, x0, x1, plot.width), cell(y, y0, y1, plot.height))
            {
                let mut b = [0u8; 4];
                put(
                    buf,
                    plot.x + cx,
                    plot.y + plot.height - 1 - cy,
                    symbol.encode_utf8(&mut b),
                    style,
                    right,
                );
            }
        };
        for s in &self.series {
            for &xy in s.points {
                point(buf, xy, s.symbol, s.style);
            }
        }
        if let Some((x, y, symbol, style)) = self.marker {
            point(buf, (x, y), symbol, style);
        }
    }
}
