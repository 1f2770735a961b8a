//! PNG figures drawn with plotters: the time history and K-functions of a
//! trace (the paper's Fig. 8) and the heatmaps of a sweep. A font is
//! embedded so that figures render the same on machines without fonts.
//! Figures come after the data and can never hold it hostage: each is
//! drawn in memory on a worker thread within a time budget, and written
//! only if it finished in time; ranges that plotters cannot put ticks on
//! in bounded time are never handed to it.

use crate::io::export::write_bytes;
use crate::io::export::WriteError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use std::path::Path;
use std::sync::Once;
use std::time::Duration;

/// The family every figure uses (the embedded DejaVu Sans).
pub(crate) const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        // A failure here only loses the text, never the figure.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

/// Why plotters could not draw a figure (the figure is then skipped).
#[derive(Debug)]
pub(crate) struct DrawError(pub String);

impl std::fmt::Display for DrawError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "drawing failed: {}", self.0)
    }
}

/// A plotters error as a [`DrawError`].
pub(crate) fn err<E: std::fmt::Display>(e: E) -> DrawError {
    DrawError(e.to_string())
}

/// What drawing a figure's panels gives.
pub(crate) type Drawn = Result<(), DrawError>;

/// How long one figure may take to draw: 30 s, or `SLIDEMAP_FIGURE_SECONDS`.
/// The default map's figures take a fraction of a second each.
pub(crate) fn figure_budget() -> Duration {
    std::env::var("SLIDEMAP_FIGURE_SECONDS")
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .map_or(Duration::from_secs(30), Duration::from_secs_f64)
}

/// Draws a PNG of `size` pixels with `draw`, in memory on a worker thread,
/// and writes it atomically if it finished within [`figure_budget`].
/// Returns whether it was written: a figure over its budget, or one the
/// plotting library fails on, is skipped with a line on stderr (its thread
/// is left to finish on its own; it touches no file). Only writing the
/// file can fail the command.
pub(crate) fn png(
    target: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Drawn + Send + 'static,
) -> Result<bool, WriteError> {
    register_font();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("figure".into())
        .spawn(move || {
            let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
            let drawn = (|| {
                let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
                root.fill(&WHITE).map_err(err)?;
                draw(&root)?;
                root.present().map_err(err)
            })();
            let _ = tx.send(drawn.map(|()| pixels));
        })
        .map_err(WriteError::at("start a thread to draw", target))?;
    let budget = figure_budget();
    let skipped = |why: String| {
        eprintln!(
            "slidemap: skipped {}: {why}; the data is written",
            target.display()
        );
        Ok(false)
    };
    let pixels = match rx.recv_timeout(budget) {
        Ok(Ok(pixels)) => pixels,
        Ok(Err(e)) => return skipped(e.to_string()),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            return skipped(format!(
                "drawing it took more than {:.1} s (SLIDEMAP_FIGURE_SECONDS)",
                budget.as_secs_f64()
            ))
        }
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            return skipped("the plotting library failed".into())
        }
    };
    let mut bytes = Vec::new();
    // The settings of plotters' own encoder (the image crate's).
    let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let encoded = (|| {
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&pixels)?;
        writer.finish()
    })();
    encoded.map_err(|e| WriteError::writing(target, e))?;
    write_bytes(target, &bytes)?;
    Ok(true)
}

/// Whether plotters can put ticks on the range `lo..hi` in bounded time:
/// finite ends, and a finite width well above the ends' rounding (its tick
/// search loops for ever on an infinite width, or on one that vanishes in
/// the ends' last digits).
pub(crate) fn markable(lo: f64, hi: f64) -> bool {
    let width = (hi - lo).abs();
    lo.is_finite()
        && hi.is_finite()
        && width.is_finite()
        && width > 0.0
        && width >= 1e-9 * lo.abs().max(hi.abs())
}

/// `lo..hi` widened by `frac` of its width on each side (at least a
/// millionth of its size), always [`markable`]: ends beyond a quarter of
/// the largest double are pulled in, so no width overflows.
pub(crate) fn pad_range(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let limit = f64::MAX / 4.0;
    let (lo, hi) = (
        lo.min(hi).clamp(-limit, limit),
        hi.max(lo).clamp(-limit, limit),
    );
    let pad = ((hi - lo) * frac).max(1e-6 * (1.0 + lo.abs().max(hi.abs())));
    (lo - pad, hi + pad)
}

/// The range of finite values, padded a little, never empty and always
/// [`markable`].
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    pad_range(lo, hi, 0.05)
}

/// A named, coloured line of (t, value) points.
pub type Series = (String, RGBColor, Vec<(f64, f64)>);

/// One panel of a time history: lines against t, optional shaded intervals
/// and a horizontal reference level.
pub(crate) struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
    pub level: Option<(String, f64)>,
}

/// Stacked time-history panels sharing the t axis, with `shaded` intervals
/// (the stick phases) drawn behind every panel. Returns whether it was
/// drawn within its budget (see [`png()`]).
pub(crate) fn time_history(
    target: &Path,
    title: String,
    t_range: (f64, f64),
    shaded: Vec<(f64, f64)>,
    panels: Vec<Panel>,
) -> Result<bool, WriteError> {
    let height = 60 + 330 * panels.len() as u32;
    let t_range = if markable(t_range.0, t_range.1) {
        t_range
    } else {
        pad_range(t_range.0, t_range.1, 0.0)
    };
    png(target, (1200, height), move |root| {
        let root = root.titled(&title, (FONT, 24)).map_err(err)?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, panel) in areas.iter().zip(&panels) {
            let all_y = panel
                .series
                .iter()
                .flat_map(|s| s.2.iter().map(|p| p.1))
                .chain(panel.level.as_ref().map(|l| l.1));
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
                .y_desc(panel.y_label.as_str())
                .label_style((FONT, 16))
                .axis_desc_style((FONT, 18))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(err)?;
            let shade = RGBColor(255, 200, 120).mix(0.45);
            let mut first = true;
            for &(a, b) in &shaded {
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
            if let Some((name, level)) = &panel.level {
                let level = *level;
                chart
                    .draw_series(LineSeries::new(
                        [(t_range.0, level), (t_range.1, level)],
                        BLACK.stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(name.as_str())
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
                    .label(name.as_str())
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

/// How a heatmap maps values to colours.
pub(crate) enum HeatScale {
    /// Viridis from `lo` to `hi`, with a colour bar labelled `label`.
    Continuous { label: String, lo: f64, hi: f64 },
    /// Blue below zero, white at zero, red above, saturating at `lo` < 0
    /// and `hi` > 0, each side on its own scale (for signed quantities such
    /// as lambda1, whose positive values are much smaller than its negative
    /// ones).
    Diverging { label: String, lo: f64, hi: f64 },
    /// Value k (an integer) is drawn in `categories[k].1`, with a legend.
    Categories(&'static [(&'static str, RGBColor)]),
}

/// Colour for values that are NaN (diverged instances).
const MISSING: RGBColor = RGBColor(200, 200, 200);

/// One axis of a heatmap: its label and the first and last cell centres.
pub(crate) struct HeatAxis {
    pub label: String,
    pub start: f64,
    pub end: f64,
    pub count: usize,
}

impl HeatAxis {
    /// The plotted range, half a cell beyond the first and last centres,
    /// and the axis label. A range that cannot be marked (its width
    /// overflows, or is lost in its ends' rounding) is drawn in cell
    /// indices, and the label says so.
    fn range(&self) -> ((f64, f64), String) {
        let half = if self.count > 1 {
            0.5 * (self.end - self.start) / (self.count - 1) as f64
        } else {
            0.5 * self.start.abs().max(1.0)
        };
        let (lo, hi) = (self.start - half, self.end + half);
        if markable(lo, hi) {
            return ((lo, hi), self.label.clone());
        }
        let label = format!(
            "{}: cell index ({} to {} cannot be marked)",
            self.label,
            crate::core::parse::short(self.start),
            crate::core::parse::short(self.end)
        );
        ((-0.5, self.count as f64 - 0.5), label)
    }
}

impl HeatScale {
    /// The colour of `v`.
    fn colour(&self, v: f64) -> RGBColor {
        if !v.is_finite() {
            return MISSING;
        }
        match self {
            HeatScale::Continuous { lo, hi, .. } => {
                let t = if hi > lo {
                    ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
                } else {
                    0.5
                };
                ViridisRGB::get_color(t)
            }
            HeatScale::Diverging { lo, hi, .. } => {
                let side = if v < 0.0 { -lo } else { *hi };
                let t = (v / side.max(f64::MIN_POSITIVE)).clamp(-1.0, 1.0);
                let (end, a) = if t < 0.0 {
                    ((33.0, 102.0, 172.0), -t)
                } else {
                    ((178.0, 24.0, 43.0), t)
                };
                let mix = |e: f64| (255.0 + (e - 255.0) * a).round() as u8;
                RGBColor(mix(end.0), mix(end.1), mix(end.2))
            }
            HeatScale::Categories(c) => c[(v.max(0.0) as usize).min(c.len() - 1)].1,
        }
    }

    /// Beside the map: the colour bar of a continuous or diverging scale
    /// (over a range padded until its ends can be marked), or the legend
    /// of categories.
    fn key<DB: DrawingBackend>(&self, side: &DrawingArea<DB, Shift>) -> Drawn {
        let (label, lo, hi) = match self {
            HeatScale::Diverging { label, lo, hi } | HeatScale::Continuous { label, lo, hi } => {
                (label, *lo, *hi)
            }
            HeatScale::Categories(cats) => {
                let style = TextStyle::from((FONT, 18).into_font());
                for (k, (name, c)) in cats.iter().enumerate() {
                    let y = 80 + 40 * k as i32;
                    side.draw(&Rectangle::new([(10, y), (34, y + 24)], c.filled()))
                        .map_err(err)?;
                    side.draw(&Text::new(name.to_string(), (42, y + 3), style.clone()))
                        .map_err(err)?;
                }
                return Ok(());
            }
        };
        let (lo, hi) = match (hi > lo, markable(lo, hi)) {
            (true, true) => (lo, hi),
            (true, false) => pad_range(lo, hi, 0.0),
            (false, _) => pad_range(lo - 0.5, lo + 0.5, 0.0),
        };
        let mut bar = ChartBuilder::on(side)
            .margin_top(40)
            .margin_bottom(70)
            .margin_right(20)
            .y_label_area_size(70)
            .caption(label, (FONT, 18))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(err)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .label_style((FONT, 15))
            .draw()
            .map_err(err)?;
        let bands = 200;
        bar.draw_series((0..bands).map(|b| {
            let a = lo + (hi - lo) * b as f64 / bands as f64;
            let c = lo + (hi - lo) * (b + 1) as f64 / bands as f64;
            Rectangle::new([(0.0, a), (1.0, c)], self.colour(0.5 * (a + c)).filled())
        }))
        .map_err(err)?;
        Ok(())
    }
}

/// A heatmap of `values` (row-major, x fastest) with axes, title and a colour
/// bar or legend, and `overlay` points on top. Each pixel takes the colour
/// of the cell under it, so any grid size renders crisply. Returns whether
/// it was drawn within its budget (see [`png()`]).
pub(crate) fn heatmap(
    target: &Path,
    title: String,
    x: HeatAxis,
    y: HeatAxis,
    values: Vec<f64>,
    scale: HeatScale,
    overlay: Vec<(f64, f64)>,
) -> Result<bool, WriteError> {
    png(target, (1100, 900), move |root| {
        let root = root.titled(&title, (FONT, 22)).map_err(err)?;
        let (main, side) = root.split_horizontally(900);
        let ((x0, x1), x_label) = x.range();
        let ((y0, y1), y_label) = y.range();
        // The overlaid points (located boundaries) are in data
        // coordinates: drawn only where the axes are.
        let overlay = if x_label == x.label && y_label == y.label {
            overlay
        } else {
            Vec::new()
        };
        let mut chart = ChartBuilder::on(&main)
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 20))
            .draw()
            .map_err(err)?;
        let area = chart.plotting_area();
        let (xr, yr) = area.get_pixel_range();
        let (w, h) = (
            (xr.end - xr.start).max(1) as usize,
            (yr.end - yr.start).max(1) as usize,
        );
        let raw = area.strip_coord_spec();
        for py in 0..h {
            // Pixel rows run top-down; y grows upward.
            let iy = ((h - 1 - py) * y.count / h).min(y.count - 1);
            for px in 0..w {
                let ix = (px * x.count / w).min(x.count - 1);
                let c = scale.colour(values[iy * x.count + ix]);
                raw.draw_pixel((px as i32, py as i32), &c).map_err(err)?;
            }
        }
        chart
            .draw_series(overlay.iter().map(|&p| Circle::new(p, 2, BLACK.filled())))
            .map_err(err)?;
        scale.key(&side)
    })
}
