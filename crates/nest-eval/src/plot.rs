//! The per-horizon error plot, as PNG and SVG, with no system font dependency.
//!
//! plotters is built without its `ttf` feature (which needs fontconfig / system fonts) and with
//! `ab_glyph`: the text is rendered from DejaVu Sans, bundled in `assets/DejaVuSans.ttf` (its
//! licence is `assets/LICENSE_DEJAVU`) and registered once as the `sans-serif` family.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::accumulate::StepStats;
use crate::error::{EvalError, Result};

/// The bundled DejaVu Sans.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font as `sans-serif` (once); every figure of nest-eval calls this
/// before drawing text.
pub(crate) fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(EvalError::Plot(
            "the bundled DejaVuSans.ttf could not be loaded".into(),
        ))
    }
}

/// One line of the plot: a label and `(seconds, error in metres)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct HorizonSeries {
    /// Legend label.
    pub name: String,
    /// `(seconds, value)`, ascending in seconds.
    pub points: Vec<(f64, f64)>,
}

impl HorizonSeries {
    /// The RMSE per step of an evaluation's [`StepStats`] (steps without data are skipped).
    pub fn rmse(name: impl Into<String>, steps: &[StepStats]) -> Self {
        Self {
            name: name.into(),
            points: steps
                .iter()
                .filter_map(|s| s.rmse.map(|v| (s.seconds, v)))
                .collect(),
        }
    }

    /// The mean L2 error per step of an evaluation's [`StepStats`].
    pub fn mean_l2(name: impl Into<String>, steps: &[StepStats]) -> Self {
        Self {
            name: name.into(),
            points: steps
                .iter()
                .filter_map(|s| s.mean_l2.map(|v| (s.seconds, v)))
                .collect(),
        }
    }
}

/// Width and height of the plot in pixels.
pub const SIZE: (u32, u32) = (900, 560);

/// A plotters error as an [`EvalError::Plot`].
pub(crate) fn err<E: std::fmt::Debug>(e: E) -> EvalError {
    EvalError::Plot(format!("{e:?}"))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[HorizonSeries],
    title: &str,
    y_label: &str,
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let points = series.iter().flat_map(|s| s.points.iter());
    let (mut x_max, mut y_max) = (0.0f64, 0.0f64);
    for &(x, y) in points {
        x_max = x_max.max(x);
        y_max = y_max.max(y);
    }
    let x_max = if x_max > 0.0 { x_max * 1.02 } else { 1.0 };
    let y_max = if y_max > 0.0 { y_max * 1.1 } else { 1.0 };
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("prediction horizon (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    for (i, s) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
            });
        chart
            .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws the error-versus-horizon plot of `series` into `png` and `svg` (either may be
/// `None`).
pub fn plot_horizon(
    series: &[HorizonSeries],
    title: &str,
    y_label: &str,
    png: Option<&Path>,
    svg: Option<&Path>,
) -> Result<()> {
    ensure_font()?;
    if let Some(path) = png {
        let root = BitMapBackend::new(path, SIZE).into_drawing_area();
        draw(&root, series, title, y_label)?;
    }
    if let Some(path) = svg {
        let root = SVGBackend::new(path, SIZE).into_drawing_area();
        draw(&root, series, title, y_label)?;
    }
    Ok(())
}
