//! PNG line charts: one figure per file, stacked panels sharing the x axis, axes labelled
//! with units. Text is drawn with the embedded DejaVu Sans font, so plotting needs no
//! system fonts.

use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

/// One curve.
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub color: RGBColor,
    pub dashed: bool,
}

impl Series {
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            color,
            dashed: false,
        }
    }

    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// One panel of a figure.
pub struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
}

pub struct Figure {
    pub title: String,
    pub x_label: String,
    pub log_x: bool,
    /// The corner of every panel the legend sits in: one the curves leave free.
    pub legend: Legend,
    pub panels: Vec<Panel>,
}

/// Corner of a panel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Legend {
    UpperRight,
    LowerRight,
    UpperLeft,
    LowerLeft,
}

impl Legend {
    fn position(self) -> SeriesLabelPosition {
        match self {
            Legend::UpperRight => SeriesLabelPosition::UpperRight,
            Legend::LowerRight => SeriesLabelPosition::LowerRight,
            Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
            Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
        }
    }
}

pub const PALETTE: [RGBColor; 6] = [
    RGBColor(0, 90, 181),
    RGBColor(220, 50, 32),
    RGBColor(0, 150, 60),
    RGBColor(120, 60, 170),
    RGBColor(230, 140, 0),
    RGBColor(90, 90, 90),
];

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The embedded font is a valid TTF; failure here would be a packaging bug.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-12 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// Splits a series into runs of finite points.
fn segments(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for (x, y) in s.x.iter().zip(&s.y) {
        if x.is_finite() && y.is_finite() {
            if let Some(v) = out.last_mut() {
                v.push((*x, *y));
            }
        } else if out.last().is_some_and(|v| !v.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|v| !v.is_empty());
    out
}

/// Pixels of a panel that are not plotting area: its margins and the x label area.
const PANEL_FRAME_PX: u32 = 2 * 12 + 45;
/// Height of one legend row and of the legend box's frame [px] (14 px labels).
const LEGEND_ROW_PX: f64 = 19.0;
const LEGEND_FRAME_PX: f64 = 14.0;

/// Widens the y range `(y0, y1)` so that a band along the legend's edge (top for an upper
/// legend, bottom for a lower one) is free of data: a legend of `rows` entries in a panel
/// `height_px` high then never covers a curve.
fn legend_band((y0, y1): (f64, f64), rows: usize, height_px: u32, legend: Legend) -> (f64, f64) {
    let plot_px = height_px.saturating_sub(PANEL_FRAME_PX).max(1) as f64;
    let legend_px = rows as f64 * LEGEND_ROW_PX + LEGEND_FRAME_PX;
    // At most half the panel for the legend; more would squash the data to nothing.
    let share = (legend_px / plot_px).min(0.5);
    let span = (y1 - y0) / (1.0 - share);
    match legend {
        Legend::UpperRight | Legend::UpperLeft => (y0, y0 + span),
        Legend::LowerRight | Legend::LowerLeft => (y1 - span, y1),
    }
}

/// Draws `fig` into a PNG at `path`.
pub fn draw(path: &Path, fig: &Figure) -> anyhow::Result<()> {
    register_font();
    let height = 60 + 300 * fig.panels.len() as u32;
    let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(&fig.title, ("sans-serif", 24).into_font())?;
    let areas = root.split_evenly((fig.panels.len(), 1));
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        // Each panel spans its own data, so a panel of a shorter range (fig. 4's arm length
        // beside its suspension travel) has no empty stretch.
        let x_all = || panel.series.iter().flat_map(|s| s.x.iter().copied());
        let (x0, x1) = if fig.log_x {
            let lo = x_all().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
            let hi = x_all().fold(0.0f64, f64::max);
            (lo, hi)
        } else {
            bounds(x_all())
        };
        let (y0, y1) = legend_band(
            bounds(panel.series.iter().flat_map(|s| s.y.iter().copied())),
            panel.series.len(),
            area.dim_in_pixel().1,
            fig.legend,
        );
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(90);
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(fig.x_label.as_str())
                    .y_desc(panel.y_label.as_str())
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .draw()?;
                for s in &panel.series {
                    let style = s.color.stroke_width(2);
                    // A non-finite sample breaks the curve instead of being bridged.
                    for (k, seg) in segments(s).into_iter().enumerate() {
                        let drawn = if s.dashed {
                            chart.draw_series(DashedLineSeries::new(seg, 8, 5, style))?
                        } else {
                            chart.draw_series(LineSeries::new(seg, style))?
                        };
                        if k == 0 {
                            // The legend's sample is dashed like its curve: two strokes
                            // with a gap, or one unbroken.
                            let gap = if s.dashed { (7, 13) } else { (10, 10) };
                            drawn.label(s.label.as_str()).legend(move |(x, y)| {
                                EmptyElement::at((x, y))
                                    + PathElement::new(vec![(0, 0), (gap.0, 0)], style)
                                    + PathElement::new(vec![(gap.1, 0), (20, 0)], style)
                            });
                        }
                    }
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 14))
                    .position(fig.legend.position())
                    .draw()?;
            }};
        }
        if fig.log_x {
            body!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?);
        } else {
            body!(builder.build_cartesian_2d(x0..x1, y0..y1)?);
        }
    }
    root.present()?;
    Ok(())
}
