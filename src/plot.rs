//! PNG figures drawn with plotters: the time history and K-functions of a
//! trace (the paper's Fig. 8) and the heatmaps of a sweep. A font is
//! embedded so that figures render the same on machines without fonts.

use crate::export::write_via_temp;
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // A failure here only loses the text, never the figure.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e:?}")
}

/// Draws a PNG of `size` pixels atomically with `draw`.
pub fn png(
    target: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    write_via_temp(target, |tmp| {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
        Ok(())
    })
}

/// The range of finite values, padded a little, never empty.
pub fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6 * (1.0 + hi.abs()));
    (lo - pad, hi + pad)
}

/// One panel of a time history: lines against t, optional shaded intervals
/// and a horizontal reference level.
pub struct Panel<'a> {
    pub y_label: &'a str,
    pub series: Vec<(&'a str, RGBColor, Vec<(f64, f64)>)>,
    pub level: Option<(&'a str, f64)>,
}

/// Stacked time-history panels sharing the t axis, with `shaded` intervals
/// (the stick phases) drawn behind every panel.
pub fn time_history(
    target: &Path,
    title: &str,
    t_range: (f64, f64),
    shaded: &[(f64, f64)],
    panels: &[Panel],
) -> Result<()> {
    let height = 60 + 330 * panels.len() as u32;
    png(target, (1200, height), |root| {
        let root = root.titled(title, (FONT, 24)).map_err(err)?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, panel) in areas.iter().zip(panels) {
            let all_y = panel
                .series
                .iter()
                .flat_map(|s| s.2.iter().map(|p| p.1))
                .chain(panel.level.map(|l| l.1));
            let (y0, y1) = padded_range(all_y);
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(80)
                .build_cartesian_2d(t_range.0..t_range.1, y0..y1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("t")
                .y_desc(panel.y_label)
                .label_style((FONT, 16))
                .axis_desc_style((FONT, 18))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(err)?;
            let shade = RGBColor(255, 200, 120).mix(0.45);
            let mut first = true;
            for &(a, b) in shaded {
                let (a, b) = (a.max(t_range.0), b.min(t_range.1));
                if b <= a {
                    continue;
                }
                let s = chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(a, y0), (b, y1)],
                        shade.filled(),
                    )))
                    .map_err(err)?;
                if first {
                    s.label("stick").legend(move |(x, y)| {
                        Rectangle::new([(x, y - 6), (x + 16, y + 6)], shade.filled())
                    });
                    first = false;
                }
            }
            if let Some((name, level)) = panel.level {
                chart
                    .draw_series(LineSeries::new(
                        [(t_range.0, level), (t_range.1, level)],
                        BLACK.stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(name)
                    .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK));
            }
            for (name, color, points) in &panel.series {
                let color = *color;
                chart
                    .draw_series(LineSeries::new(
                        points.iter().copied(),
                        color.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(*name)
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 16))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(err)?;
        }
        Ok(())
    })
}
