//! PNG figures drawn with plotters: the time history and K-functions of a
//! trace (the paper's Fig. 8) and the heatmaps of a sweep. A font is
//! embedded so that figures render the same on machines without fonts.
//! Figures come after the data and can never hold it hostage: each is
//! drawn in memory on a worker thread within a time budget, and written
//! only if it finished in time; ranges that plotters cannot put ticks on
//! in bounded time are never handed to it.

use crate::io::export::write_bytes;
use crate::io::export::WriteError;
use crate::io::style::{diverging, label, share, symbol, tick, STICK_SHADE};
pub(crate) use crate::io::style::{FigureFormat, FigureStyle};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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

/// A figure that draws itself on any plotters backend: a bitmap for PNG,
/// text and paths for SVG.
pub(crate) trait Figure: Send + 'static {
    /// Width and height, in pixels, in `style`.
    fn size(&self, style: &FigureStyle) -> (u32, u32);
    /// Draws the figure on `root` (filled white), its pixel blocks through
    /// `raster`.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        raster: &mut Raster,
    ) -> Drawn;
}

/// The pixel blocks of a figure (a heatmap's cells): drawn pixel by pixel
/// on a bitmap, and kept as one image each for a vector figure, which
/// embeds them as PNG (as matplotlib does), its text staying text.
pub(crate) struct Raster {
    vector: bool,
    /// Position and size in the figure's pixels, and the RGB pixels.
    images: Vec<(i32, i32, usize, usize, Vec<u8>)>,
}

impl Raster {
    /// Paints all of `area`, its pixel (column, row) from the top left in
    /// `colour(column, row, width, height)`.
    pub(crate) fn paint<DB: DrawingBackend>(
        &mut self,
        area: &DrawingArea<DB, Shift>,
        colour: impl Fn(usize, usize, usize, usize) -> RGBColor,
    ) -> Drawn {
        let (xr, yr) = area.get_pixel_range();
        let (w, h) = (
            (xr.end - xr.start).max(1) as usize,
            (yr.end - yr.start).max(1) as usize,
        );
        if self.vector {
            let mut rgb = Vec::with_capacity(w * h * 3);
            for py in 0..h {
                for px in 0..w {
                    let c = colour(px, py, w, h);
                    rgb.extend([c.0, c.1, c.2]);
                }
            }
            self.images.push((xr.start, yr.start, w, h, rgb));
            return Ok(());
        }
        for py in 0..h {
            for px in 0..w {
                area.draw_pixel((px as i32, py as i32), &colour(px, py, w, h))
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}

/// A drawn figure, before it is encoded.
enum Drawing {
    Pixels(Vec<u8>),
    Svg(String),
}

/// Draws `figure` in `style`, in memory on a worker thread, and writes it
/// atomically as `stem` with the format's extension if it finished within
/// [`figure_budget`]. Returns the file's name if it was written: a figure
/// over its budget, or one the plotting library fails on, is skipped with
/// a line on stderr (its thread is left to finish on its own; it touches
/// no file). Only writing the file can fail the command.
pub(crate) fn save<F: Figure>(
    stem: &Path,
    style: &FigureStyle,
    figure: F,
) -> Result<Option<String>, WriteError> {
    // Appended, not set: a stem may hold a dot (fig8_fs_1.5).
    let mut name = stem.as_os_str().to_owned();
    name.push(".");
    name.push(style.format.extension());
    let target = std::path::PathBuf::from(name);
    let bytes = match encode(style, figure) {
        Ok(bytes) => bytes,
        Err(why) => {
            eprintln!(
                "slidemap: skipped {}: {why}; the data is written",
                target.display()
            );
            return Ok(None);
        }
    };
    write_bytes(&target, &bytes)?;
    Ok(target.file_name().map(|n| n.to_string_lossy().into_owned()))
}

/// Draws `figure` in `style` on a worker thread, and gives back the file's
/// bytes (PNG or SVG) if it finished within [`figure_budget`]; else why
/// not (its thread is left to finish on its own).
pub(crate) fn encode<F: Figure>(style: &FigureStyle, figure: F) -> Result<Vec<u8>, String> {
    register_font();
    let size = figure.size(style);
    let (tx, rx) = std::sync::mpsc::channel();
    let style_in = *style;
    std::thread::Builder::new()
        .name("figure".into())
        .spawn(move || {
            let _ = tx.send(render(&figure, &style_in, size));
        })
        .map_err(|e| format!("no thread to draw it on: {e}"))?;
    let budget = figure_budget();
    let drawing = match rx.recv_timeout(budget) {
        Ok(Ok(drawing)) => drawing,
        Ok(Err(e)) => return Err(e.to_string()),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            return Err(format!(
                "drawing it took more than {:.1} s (SLIDEMAP_FIGURE_SECONDS)",
                budget.as_secs_f64()
            ))
        }
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            return Err("the plotting library failed".into())
        }
    };
    match drawing {
        Drawing::Pixels(pixels) => encode_png(&pixels, size.0 as usize, size.1 as usize)
            .map_err(|e| format!("encoding it as PNG failed: {e}")),
        Drawing::Svg(text) => Ok(text.into_bytes()),
    }
}

/// Draws `figure` on the backend of `style`'s format.
fn render<F: Figure>(
    figure: &F,
    style: &FigureStyle,
    size: (u32, u32),
) -> Result<Drawing, DrawError> {
    let vector = style.format == FigureFormat::Svg;
    let mut raster = Raster {
        vector,
        images: Vec::new(),
    };
    if !vector {
        let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            figure.draw(&root, style, &mut raster)?;
            root.present().map_err(err)?;
        }
        return Ok(Drawing::Pixels(pixels));
    }
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        figure.draw(&root, style, &mut raster)?;
        root.present().map_err(err)?;
    }
    // The pixel blocks go under everything else, right after the
    // background (the first element).
    let at = text
        .find("<svg")
        .and_then(|i| text[i..].find("/>").map(|j| i + j + 2))
        .ok_or_else(|| DrawError("the SVG has no background".into()))?;
    let mut images = String::new();
    for (x, y, w, h, rgb) in &raster.images {
        let png = encode_png(rgb, *w, *h).map_err(err)?;
        images.push_str(&format!(
            "\n<image x=\"{x}\" y=\"{y}\" width=\"{w}\" height=\"{h}\" preserveAspectRatio=\"none\" style=\"image-rendering:pixelated\" href=\"data:image/png;base64,{}\"/>",
            base64(&png)
        ));
    }
    text.insert_str(at, &images);
    Ok(Drawing::Svg(physical_size(&text, size)))
}

/// An SVG's `width` and `height` in inches at [`FigureStyle::DPI`] (its
/// `viewBox` stays in pixels), so that a journal's tools place it at its
/// print size: `width="3.5in"` for a 1050-pixel column.
fn physical_size(svg: &str, (w, h): (u32, u32)) -> String {
    let inches = |px: u32| {
        let text = format!("{:.3}", px as f64 / FigureStyle::DPI);
        let text = text.trim_end_matches('0').trim_end_matches('.');
        format!("{text}in")
    };
    svg.replacen(
        &format!("<svg width=\"{w}\" height=\"{h}\""),
        &format!("<svg width=\"{}\" height=\"{}\"", inches(w), inches(h)),
        1,
    )
}

/// RGB pixels as PNG bytes, with the settings of plotters' own encoder
/// (the image crate's).
pub(crate) fn encode_png(pixels: &[u8], w: usize, h: usize) -> Result<Vec<u8>, png::EncodingError> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, w as u32, h as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(pixels)?;
    writer.finish()?;
    Ok(bytes)
}

/// Standard base64 (RFC 4648, padded).
pub(crate) fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ABC[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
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
    // A flat series (a stuck speed) gets a range its ticks can label in a
    // few digits.
    let least = 1e-3 * (1.0 + lo.abs().max(hi.abs()));
    if hi - lo < least {
        let mid = 0.5 * (lo + hi);
        return pad_range(mid - least, mid + least, 0.05);
    }
    pad_range(lo, hi, 0.05)
}

/// A chart over f64 by f64.
pub(crate) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws a chart's axes in the figure style: no grid, ticks as [`tick`]
/// writes them at 8 pt, labels at 9 pt; `x_label` only where given (one
/// shared label under stacked panels).
pub(crate) fn axes<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    style: &FigureStyle,
    (x_label, y_label): (Option<&str>, &str),
    (x_ticks, y_ticks): (usize, usize),
) -> Drawn {
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh()
        .y_desc(y_label)
        .x_labels(x_ticks)
        .y_labels(y_ticks)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, style.pt(8.0)))
        .axis_desc_style((FONT, style.pt(9.0)));
    if let Some(x) = x_label {
        mesh.x_desc(x);
    }
    mesh.draw().map_err(err)
}

/// A named, coloured line of (t, value) points.
pub type Series = (String, RGBColor, Vec<(f64, f64)>);

/// One panel of a time history: lines against t, optional shaded intervals
/// and a horizontal reference level.
pub(crate) struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
    pub level: Option<(String, f64)>,
    /// Points rather than lines (a bifurcation diagram's section points).
    pub dots: bool,
}

/// Stacked time-history panels sharing the t axis, with `shaded` intervals
/// (the stick phases) drawn behind every panel.
pub(crate) struct TimeHistory {
    pub title: String,
    pub subtitle: String,
    pub t_range: (f64, f64),
    /// The shared axis's label (t with its unit, or a parameter's).
    pub t_label: String,
    pub shaded: Vec<(f64, f64)>,
    /// What the shaded intervals are, in the legend.
    pub shaded_name: String,
    pub panels: Vec<Panel>,
}

impl Figure for TimeHistory {
    fn size(&self, style: &FigureStyle) -> (u32, u32) {
        let w = style.width_px;
        (
            w,
            style.pt(40.0) + (w as f64 * 0.36) as u32 * self.panels.len() as u32,
        )
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        _raster: &mut Raster,
    ) -> Drawn {
        let t_range = if markable(self.t_range.0, self.t_range.1) {
            self.t_range
        } else {
            pad_range(self.t_range.0, self.t_range.1, 0.0)
        };
        let root = titles(root, style, &self.title, &self.subtitle)?;
        let areas = root.split_evenly((self.panels.len(), 1));
        let last = self.panels.len() - 1;
        for (k, (whole, panel)) in areas.iter().zip(&self.panels).enumerate() {
            // The legend beside the panel, where it covers no line.
            let key_width = (whole.dim_in_pixel().0 as f64 * 0.24) as u32;
            let (area, key) = whole.split_horizontally(whole.dim_in_pixel().0 - key_width);
            let area = &area;
            let all_y = panel
                .series
                .iter()
                .flat_map(|s| s.2.iter().map(|p| p.1))
                .chain(panel.level.as_ref().map(|l| l.1));
            let (y0, y1) = padded_range(all_y);
            let mut chart = ChartBuilder::on(area)
                .margin(style.pt(4.0))
                .x_label_area_size(style.pt(if k == last { 22.0 } else { 10.0 }))
                .y_label_area_size(style.pt(30.0))
                .build_cartesian_2d(t_range.0..t_range.1, y0..y1)
                .map_err(err)?;
            let x_label = (k == last).then_some(self.t_label.as_str());
            axes(&mut chart, style, (x_label, &panel.y_label), (6, 5))?;
            let shade = STICK_SHADE.0.mix(STICK_SHADE.1);
            chart
                .draw_series(self.shaded.iter().filter_map(|&(a, b)| {
                    let (a, b) = (a.max(t_range.0), b.min(t_range.1));
                    (b > a).then(|| Rectangle::new([(a, y0), (b, y1)], shade.filled()))
                }))
                .map_err(err)?;
            if let Some((_, level)) = &panel.level {
                chart
                    .draw_series(LineSeries::new(
                        [(t_range.0, *level), (t_range.1, *level)],
                        BLACK.stroke_width(style.pt(0.6)),
                    ))
                    .map_err(err)?;
            }
            for (_, color, points) in &panel.series {
                if panel.dots {
                    let size = style.pt(0.8).max(1);
                    chart
                        .draw_series(points.iter().map(|&p| Circle::new(p, size, color.filled())))
                        .map_err(err)?;
                } else {
                    chart
                        .draw_series(LineSeries::new(
                            points.iter().copied(),
                            color.stroke_width(style.pt(0.9)),
                        ))
                        .map_err(err)?;
                }
            }
            let mut entries: Vec<(String, RGBColor, bool)> = Vec::new();
            if self
                .shaded
                .iter()
                .any(|&(a, b)| b > t_range.0 && a < t_range.1)
            {
                entries.push((self.shaded_name.clone(), STICK_SHADE.0, true));
            }
            if let Some((name, _)) = &panel.level {
                entries.push((name.clone(), BLACK, false));
            }
            entries.extend(panel.series.iter().map(|(n, c, _)| (n.clone(), *c, false)));
            line_key(&key, style, &entries)?;
        }
        Ok(())
    }
}

/// A legend of lines (or, where `filled`, shaded boxes) in `area`.
fn line_key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: &FigureStyle,
    entries: &[(String, RGBColor, bool)],
) -> Drawn {
    let text = TextStyle::from((FONT, style.pt(8.0)).into_font());
    let (step, swatch) = (style.pt(11.0) as i32, style.pt(10.0) as i32);
    let x = style.pt(4.0) as i32;
    for (k, (name, colour, filled)) in entries.iter().enumerate() {
        let y = style.pt(8.0) as i32 + step * k as i32;
        let mid = y + style.pt(4.0) as i32;
        if *filled {
            area.draw(&Rectangle::new(
                [(x, y), (x + swatch, mid * 2 - y)],
                colour.mix(STICK_SHADE.1).filled(),
            ))
            .map_err(err)?;
        } else {
            area.draw(&PathElement::new(
                [(x, mid), (x + swatch, mid)],
                colour.stroke_width(style.pt(0.9)),
            ))
            .map_err(err)?;
        }
        area.draw(&Text::new(
            name.clone(),
            (x + swatch * 3 / 2, y),
            text.clone(),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// How a heatmap maps values to colours.
pub(crate) enum HeatScale {
    /// Viridis from `lo` to `hi`, with a colour bar labelled `label`.
    Continuous { label: String, lo: f64, hi: f64 },
    /// The sign of a value first (a Lyapunov exponent's): Moreland's
    /// cool-to-warm map with each side sized by its own values, the cool
    /// side from `lo` (< 0) up to the light grey at zero, the warm side
    /// from a clear warm tint just above zero ([`SIGNED_FLOOR`] of the way)
    /// to the full warm colour at `hi` (> 0), so that any positive value
    /// stands out however small it is beside the negative ones; its colour
    /// bar, labelled `label`, marks the zero level.
    Signed { label: String, lo: f64, hi: f64 },
    /// Value k (an integer code) is drawn in the colour of its class, and
    /// the legend lists the classes given (those that occur, with their
    /// shares).
    Categories(Vec<Class>),
}

/// A class of a categorical heatmap: its code, its legend text, its colour.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Class {
    pub code: usize,
    pub name: String,
    pub colour: RGBColor,
}

/// The classes of `palette` (code k is `palette[k]`) that occur among
/// `codes`, each named with its share of the finite codes. NaN codes (no
/// class) are not counted.
pub(crate) fn present(codes: &[f64], palette: &[(String, RGBColor)]) -> Vec<Class> {
    let mut counts = vec![0usize; palette.len()];
    for &c in codes.iter().filter(|c| c.is_finite()) {
        counts[(c.max(0.0) as usize).min(palette.len() - 1)] += 1;
    }
    let total = counts.iter().sum();
    palette
        .iter()
        .enumerate()
        .filter(|(k, _)| counts[*k] > 0)
        .map(|(k, (name, colour))| Class {
            code: k,
            name: format!("{name} ({})", share(counts[k], total)),
            colour: *colour,
        })
        .collect()
}

/// One axis of a heatmap: the name of what it sweeps, and the first and
/// last cell centres.
pub(crate) struct HeatAxis {
    pub name: String,
    pub start: f64,
    pub end: f64,
    pub count: usize,
    /// The label, where it is not the paper's for `name` (a model file's
    /// symbol and unit).
    pub label: Option<String>,
    /// The cells the values hold, in order, where they hold only some
    /// ([`picks`]); empty where they hold every cell.
    pub picks: Vec<usize>,
}

/// The most cells a side of a map's figures draws from: a map wider or
/// taller is drawn from `FIGURE_CELLS` of its cells a side, spread evenly
/// ([`picks`]), or from as many as its heat map has pixels where that is
/// more ([`crate::io::style::heat_layout`]).
pub(crate) const FIGURE_CELLS: usize = 1024;

/// The cells a side of `count` cells is drawn from in figures `style`
/// draws: every one up to [`FIGURE_CELLS`] (and up to the heat map's
/// width in pixels, where that is more); else that many, evenly spread,
/// cell ⌊(j + ½)·count/most⌋ for the j-th. Empty where every cell is.
pub(crate) fn picks(count: usize, style: &FigureStyle) -> Vec<usize> {
    let most = FIGURE_CELLS.max(crate::io::style::heat_layout(style).0 as usize);
    if count <= most {
        return Vec::new();
    }
    (0..most)
        .map(|j| ((2 * j + 1) as u128 * count as u128 / (2 * most) as u128) as usize)
        .collect()
}

/// The cells of an `nx` by `ny` map (row-major, x fastest) that its
/// figures are drawn from ([`picks`] of each side), so that a map larger
/// than memory draws from as many cells as its figures have pixels.
#[derive(Debug, Clone)]
pub(crate) struct Picked {
    nx: usize,
    xs: Vec<usize>,
    ys: Vec<usize>,
}

impl Picked {
    pub(crate) fn new(nx: usize, ny: usize, style: &FigureStyle) -> Self {
        Self {
            nx,
            xs: picks(nx, style),
            ys: picks(ny, style),
        }
    }

    /// Every cell of a map.
    pub(crate) fn all() -> Self {
        Self {
            nx: 1,
            xs: Vec::new(),
            ys: Vec::new(),
        }
    }

    /// How many cells are drawn from, of a map `ny` tall.
    pub(crate) fn len(&self, ny: usize) -> usize {
        let side = |p: &[usize], n: usize| if p.is_empty() { n } else { p.len() };
        side(&self.xs, self.nx) * side(&self.ys, ny)
    }

    /// Whether cell `k` is drawn from.
    pub(crate) fn holds(&self, k: usize) -> bool {
        let held = |picks: &[usize], i: usize| picks.is_empty() || picks.binary_search(&i).is_ok();
        held(&self.xs, k % self.nx) && held(&self.ys, k / self.nx)
    }

    /// `figure`, its values those of the cells drawn from, in order.
    pub(crate) fn heatmap(&self, figure: Heatmap) -> Heatmap {
        Heatmap {
            x: figure.x.picked(self.xs.clone()),
            y: figure.y.picked(self.ys.clone()),
            ..figure
        }
    }
}

impl HeatAxis {
    /// The heatmap axis of a grid's axis, with `label` where it is not
    /// the paper's.
    pub(crate) fn of(a: &crate::core::grid::Axis, label: Option<String>) -> Self {
        Self {
            name: a.name.clone(),
            start: a.start,
            end: a.end,
            count: a.count,
            label,
            picks: Vec::new(),
        }
    }

    /// The axis, its values held for the cells `picks` ([`picks`]) only.
    pub(crate) fn picked(self, picks: Vec<usize>) -> Self {
        Self { picks, ..self }
    }

    /// How many values a row (or column) of the heatmap holds.
    fn held(&self) -> usize {
        if self.picks.is_empty() {
            self.count
        } else {
            self.picks.len()
        }
    }

    /// The value index of cell `i` of the axis: the nearest cell held.
    fn held_index(&self, i: usize) -> usize {
        if self.picks.is_empty() {
            return i;
        }
        let j = self.picks.partition_point(|&p| p < i);
        match (j.checked_sub(1), self.picks.get(j)) {
            (Some(below), Some(&above)) if i - self.picks[below] <= above - i => below,
            (_, Some(_)) => j,
            (below, None) => below.unwrap_or(0),
        }
    }

    /// The plotted range, half a cell beyond the first and last centres,
    /// and the axis label. A range that cannot be marked (its width
    /// overflows, or is lost in its ends' rounding) is drawn in cell
    /// indices, and the label says so.
    pub(crate) fn range(&self) -> ((f64, f64), String, bool) {
        let half = if self.count > 1 {
            0.5 * (self.end - self.start) / (self.count - 1) as f64
        } else {
            0.5 * self.start.abs().max(1.0)
        };
        let (lo, hi) = (self.start - half, self.end + half);
        if markable(lo, hi) {
            let text = self.label.clone().unwrap_or_else(|| label(&self.name));
            return ((lo, hi), text, true);
        }
        let text = format!(
            "{}: cell index ({} to {} cannot be marked)",
            symbol(&self.name),
            crate::core::parse::short(self.start),
            crate::core::parse::short(self.end)
        );
        ((-0.5, self.count as f64 - 0.5), text, false)
    }
}

/// How far along the warm side of a [`HeatScale::Signed`] the smallest
/// positive value is drawn.
pub(crate) const SIGNED_FLOOR: f64 = 0.35;

impl HeatScale {
    /// Colour for values that are NaN (diverged instances).
    pub(crate) const MISSING: RGBColor = RGBColor(200, 200, 200);

    /// The colour of `v`.
    pub(crate) fn colour(&self, v: f64) -> RGBColor {
        if !v.is_finite() {
            return Self::MISSING;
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
            HeatScale::Signed { lo, hi, .. } => match v {
                v if v > 0.0 => {
                    diverging(SIGNED_FLOOR + (1.0 - SIGNED_FLOOR) * v / hi.max(f64::MIN_POSITIVE))
                }
                v if v < 0.0 => diverging(-v / lo.min(-f64::MIN_POSITIVE)),
                _ => diverging(0.0),
            },
            HeatScale::Categories(classes) => {
                let code = v.max(0.0) as usize;
                classes
                    .iter()
                    .find(|c| c.code == code)
                    .map_or(Self::MISSING, |c| c.colour)
            }
        }
    }

    /// The width the key wants beside the map: a colour bar's, or the
    /// widest legend entry's of its classes and of `siblings` if wider.
    fn key_wanted<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        siblings: &[String],
    ) -> Result<u32, DrawError> {
        let own = match self {
            HeatScale::Categories(classes) => classes.iter().map(|c| c.name.as_str()).collect(),
            _ => Vec::new(),
        };
        let text = TextStyle::from((FONT, style.pt(8.0)).into_font());
        let mut widest = 0;
        for name in own.into_iter().chain(siblings.iter().map(String::as_str)) {
            widest = widest.max(root.estimate_text_size(name, &text).map_err(err)?.0);
        }
        Ok(style.pt(80.0).max(widest + style.pt(8.0 * 1.5 + 14.0)))
    }

    /// A colour bar's label and the range it spans (classes have none:
    /// their label is empty, their range 0 to 1).
    pub(crate) fn range(&self) -> (&str, f64, f64) {
        match self {
            HeatScale::Continuous { label, lo, hi } => (label, *lo, *hi),
            HeatScale::Signed { label, lo, hi } => (label, *lo, *hi),
            HeatScale::Categories(_) => ("", 0.0, 1.0),
        }
    }

    /// Beside the map: the colour bar of a continuous or diverging scale
    /// (over a range padded until its ends can be marked), painted pixel
    /// by pixel, or the legend of the classes.
    fn key<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        raster: &mut Raster,
        marks: &[Marked],
    ) -> Drawn {
        let (label, lo, hi) = match self {
            HeatScale::Categories(classes) => {
                let entries: Vec<(Swatch, &str)> = classes
                    .iter()
                    .map(|c| (Swatch::Colour(c.colour), c.name.as_str()))
                    .chain(
                        marks
                            .iter()
                            .map(|m| (Swatch::Mark(m.mark), m.name.as_str())),
                    )
                    .collect();
                // The type 8 pt, or smaller (to 5 pt) where the entries,
                // wrapped, would run past the key's foot.
                let room_below = side.dim_in_pixel().1 as i32 - style.pt(16.0) as i32;
                let mut points = 8.0;
                let layout = loop {
                    let laid = legend_lines(side, style, points, &entries)?;
                    let gap = (!marks.is_empty() as i32) * style.pt(points * 0.6) as i32;
                    if laid.1 + gap <= room_below || points <= 5.0 {
                        break laid.0;
                    }
                    points -= 0.5;
                };
                let text = TextStyle::from((FONT, style.pt(points)).into_font());
                let line = style.pt(points * 1.25) as i32;
                let swatch_side = style.pt(8.0) as i32;
                let mut y = style.pt(16.0) as i32;
                for (k, ((swatch, _), lines)) in entries.iter().zip(layout).enumerate() {
                    if k == classes.len() {
                        // The overlaid kinds after the classes, a gap between.
                        y += line / 2;
                    }
                    match swatch {
                        Swatch::Colour(colour) => {
                            let square = [(0, y), (swatch_side, y + swatch_side)];
                            side.draw(&Rectangle::new(square, colour.filled()))
                                .map_err(err)?;
                            side.draw(&Rectangle::new(square, BLACK)).map_err(err)?;
                        }
                        Swatch::Mark(shape) => {
                            let r = mark_radius(style);
                            mark(side, (swatch_side / 2, y + swatch_side / 2), *shape, r)?;
                        }
                    }
                    for l in lines {
                        side.draw(&Text::new(
                            l,
                            (swatch_side + swatch_side / 2, y),
                            text.clone(),
                        ))
                        .map_err(err)?;
                        y += line;
                    }
                    y += line / 3;
                }
                return Ok(());
            }
            scale => scale.range(),
        };
        let (lo, hi) = match (hi > lo, markable(lo, hi)) {
            (true, true) => (lo, hi),
            (true, false) => pad_range(lo, hi, 0.0),
            (false, _) => pad_range(lo - 0.5, lo + 0.5, 0.0),
        };
        // The bar, then its ticks and its title to its right: nothing
        // stands between the map and the bar, and no tick touches it. A
        // key made wider for its siblings' legends keeps a bar's width.
        let wide = side.dim_in_pixel().0;
        let side = &side.split_horizontally(wide.min(style.pt(80.0))).0;
        let mut bar = ChartBuilder::on(side)
            .margin_top(style.pt(16.0))
            .margin_bottom(style.pt(24.0))
            .margin_left(style.pt(16.0))
            .margin_right(style.pt(4.0))
            .right_y_label_area_size(style.pt(40.0))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(err)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .set_tick_mark_size(LabelAreaPosition::Right, style.pt(3.0) as i32)
            .y_desc(label)
            .axis_desc_style((FONT, style.pt(9.0)))
            .label_style((FONT, style.pt(8.0)))
            .y_label_formatter(&|v| tick(*v))
            .y_labels(6)
            .draw()
            .map_err(err)?;
        let area = bar.plotting_area().strip_coord_spec();
        raster.paint(&area, |_, py, _, h| {
            let t = 1.0 - (py as f64 + 0.5) / h as f64;
            self.colour(lo + (hi - lo) * t)
        })?;
        bar.plotting_area()
            .draw(&Rectangle::new([(0.0, lo), (1.0, hi)], BLACK))
            .map_err(err)?;
        if matches!(self, HeatScale::Signed { .. }) && lo < 0.0 && hi > 0.0 {
            // The zero level, where the sign changes.
            bar.plotting_area()
                .draw(&PathElement::new(
                    vec![(0.0, 0.0), (1.0, 0.0)],
                    BLACK.stroke_width(style.pt(1.0)),
                ))
                .map_err(err)?;
        }
        Ok(())
    }
}

/// How a kind of overlaid point is drawn: each shape black with a white
/// edge (a ring white with a black one), so that it shows on every class's
/// colour and the kinds tell apart in print without colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mark {
    Dot,
    Ring,
    Triangle,
    Cross,
}

/// What stands before a legend entry: a class's colour, or an overlaid
/// kind's mark.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    Colour(RGBColor),
    Mark(Mark),
}

/// Overlaid points of one kind, named in the key under its classes.
#[derive(Debug, Clone)]
pub(crate) struct Marked {
    pub name: String,
    pub mark: Mark,
    pub points: Vec<(f64, f64)>,
}

/// Draws `mark` of radius `r` centred at pixel `(x, y)` of `area`.
fn mark<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    mark: Mark,
    r: i32,
) -> Drawn {
    let edge = |grow: i32| -> Vec<(i32, i32)> {
        let r = r + grow;
        vec![
            (x, y - r - grow),
            (x - r, y + r * 2 / 3),
            (x + r, y + r * 2 / 3),
        ]
    };
    match mark {
        Mark::Dot => {
            area.draw(&Circle::new((x, y), r + 1, WHITE.filled()))
                .map_err(err)?;
            area.draw(&Circle::new((x, y), r, BLACK.filled()))
                .map_err(err)
        }
        Mark::Ring => {
            area.draw(&Circle::new((x, y), r + 1, BLACK.filled()))
                .map_err(err)?;
            area.draw(&Circle::new((x, y), (r - 1).max(1), WHITE.filled()))
                .map_err(err)
        }
        Mark::Triangle => {
            area.draw(&Polygon::new(edge(1), WHITE.filled()))
                .map_err(err)?;
            area.draw(&Polygon::new(edge(0), BLACK.filled()))
                .map_err(err)
        }
        Mark::Cross => {
            for (colour, width) in [(WHITE, 4), (BLACK, 2)] {
                for (a, b) in [
                    ((x - r, y - r), (x + r, y + r)),
                    ((x - r, y + r), (x + r, y - r)),
                ] {
                    area.draw(&PathElement::new(vec![a, b], colour.stroke_width(width)))
                        .map_err(err)?;
                }
            }
            Ok(())
        }
    }
}

/// A key entry's lines: `name` whole where it `fits`; else its share (a
/// last " (…)") on a line of its own, a name of parts joined by " + " (a
/// model's regimes, visited together) broken after its "+"s, and a part
/// still too wide broken between its words.
fn wrapped(
    name: &str,
    fits: &dyn Fn(&str) -> Result<bool, DrawError>,
) -> Result<Vec<String>, DrawError> {
    if fits(name)? {
        return Ok(vec![name.to_string()]);
    }
    let (name, share) = match name.rfind(" (") {
        Some(at) => (&name[..at], Some(&name[at + 1..])),
        None => (name, None),
    };
    // Greedy: each word joins the line while the line fits.
    let mut lines: Vec<String> = Vec::new();
    let mut fill = |words: Vec<String>, joint: &str| -> Result<(), DrawError> {
        let mut current = String::new();
        for word in words {
            let longer = if current.is_empty() {
                word.clone()
            } else {
                format!("{current}{joint}{word}")
            };
            if !current.is_empty() && !fits(&longer)? {
                lines.push(std::mem::replace(&mut current, word));
            } else {
                current = longer;
            }
        }
        lines.push(current);
        Ok(())
    };
    let parts: Vec<&str> = name.split(" + ").collect();
    let last = parts.len() - 1;
    for (k, part) in parts.iter().enumerate() {
        let part = if k < last {
            format!("{part} +")
        } else {
            part.to_string()
        };
        fill(part.split(' ').map(str::to_string).collect(), " ")?;
    }
    lines.extend(share.map(str::to_string));
    Ok(lines)
}

/// A legend's entries wrapped to the width of `side` in type of `points`
/// (each entry's lines), and the height they take.
fn legend_lines<DB: DrawingBackend>(
    side: &DrawingArea<DB, Shift>,
    style: &FigureStyle,
    points: f64,
    entries: &[(Swatch, &str)],
) -> Result<(Vec<Vec<String>>, i32), DrawError> {
    let text = TextStyle::from((FONT, style.pt(points)).into_font());
    let swatch = style.pt(8.0) as i32;
    let room = side.dim_in_pixel().0 as i32 - swatch * 3 / 2;
    let line = style.pt(points * 1.25) as i32;
    let fits = |t: &str| -> Result<bool, DrawError> {
        Ok(side.estimate_text_size(t, &text).map_err(err)?.0 as i32 <= room)
    };
    let mut height = 0;
    let mut out = Vec::with_capacity(entries.len());
    for (_, name) in entries {
        let lines = wrapped(name, &fits)?;
        height += line * lines.len() as i32 + line / 3;
        out.push(lines);
    }
    Ok((out, height))
}

/// The radius of an overlaid mark in `style`.
fn mark_radius(style: &FigureStyle) -> i32 {
    style.pt(1.2) as i32
}

/// A heatmap of `values` (row-major, x fastest) with axes, a title and
/// subtitle, a colour bar or legend, and `overlay` points on top, each
/// kind in its own mark (named in the key under a legend of classes).
/// Each pixel takes the colour of the cell under it, so any grid size
/// renders crisply.
pub(crate) struct Heatmap {
    pub title: String,
    pub subtitle: String,
    pub x: HeatAxis,
    pub y: HeatAxis,
    pub values: Vec<f64>,
    pub scale: HeatScale,
    pub overlay: Vec<Marked>,
    /// The legend entries of the other figures of its map
    /// ([`legend_names`]), which its key is as wide as.
    pub siblings: Vec<String>,
}

/// Every legend entry of `scales` (their classes' names): what the key of
/// each of a map's figures makes room for.
pub(crate) fn legend_names<'a>(scales: impl IntoIterator<Item = &'a HeatScale>) -> Vec<String> {
    scales
        .into_iter()
        .flat_map(|s| match s {
            HeatScale::Categories(classes) => classes.iter().map(|c| c.name.clone()).collect(),
            _ => Vec::new(),
        })
        .collect()
}

impl Figure for Heatmap {
    fn size(&self, style: &FigureStyle) -> (u32, u32) {
        (style.width_px, (style.width_px as f64 * 0.78) as u32)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        raster: &mut Raster,
    ) -> Drawn {
        let root = titles(root, style, &self.title, &self.subtitle)?;
        let width = root.dim_in_pixel().0;
        // The key as wide as the widest legend entry of this map and of
        // its siblings, at least a colour bar's: the figures of one map
        // line up.
        let wanted = self.scale.key_wanted(&root, style, &self.siblings)?;
        let key = crate::io::style::key_width(width, wanted);
        let (main, side) = root.split_horizontally(width - key);
        let ((x0, x1), x_label, x_ok) = self.x.range();
        let ((y0, y1), y_label, y_ok) = self.y.range();
        let mut chart = ChartBuilder::on(&main)
            .margin(style.pt(6.0))
            .x_label_area_size(style.pt(22.0))
            .y_label_area_size(style.pt(30.0))
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        axes(&mut chart, style, (Some(&x_label), &y_label), (5, 5))?;
        let (nx, ny) = (self.x.count, self.y.count);
        let area = chart.plotting_area().strip_coord_spec();
        raster.paint(&area, |px, py, w, h| {
            // Pixel rows run top-down; y grows upward.
            let iy = self.y.held_index(((h - 1 - py) * ny / h).min(ny - 1));
            let ix = self.x.held_index((px * nx / w).min(nx - 1));
            self.scale.colour(self.values[iy * self.x.held() + ix])
        })?;
        // The overlaid points (located boundaries) are in data
        // coordinates: drawn only where the axes are.
        if x_ok && y_ok {
            let base = area.get_base_pixel();
            for kind in &self.overlay {
                for p in &kind.points {
                    let (px, py) = chart.plotting_area().map_coordinate(p);
                    mark(
                        &area,
                        (px - base.0, py - base.1),
                        kind.mark,
                        mark_radius(style),
                    )?;
                }
            }
        }
        let side = side.margin(style.pt(6.0), 0, style.pt(4.0), 0);
        self.scale.key(&side, style, raster, &self.overlay)
    }
}

/// Draws a figure's title and subtitle (each shrunk until it fits the
/// width, so no margin clips them) and gives back the area below.
pub(crate) fn titles<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    style: &FigureStyle,
    title: &str,
    subtitle: &str,
) -> Result<DrawingArea<DB, Shift>, DrawError> {
    let width = root.dim_in_pixel().0 as f64 * 0.96;
    let fitted = |text: &str, points: f64| -> Result<TextStyle<'static>, DrawError> {
        let mut size = style.pt(points) as f64;
        loop {
            let font =
                TextStyle::from((FONT, size).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
            let (w, _) = root.estimate_text_size(text, &font).map_err(err)?;
            if (w as f64) <= width || size <= 8.0 {
                return Ok(font);
            }
            size *= 0.92;
        }
    };
    let gap = style.pt(3.0) as i32;
    let mid = root.dim_in_pixel().0 as i32 / 2;
    let mut y = gap;
    for (text, points) in [(title, 9.0), (subtitle, 8.0)] {
        if text.is_empty() {
            continue;
        }
        let font = fitted(text, points)?;
        let (_, h) = root.estimate_text_size(text, &font).map_err(err)?;
        root.draw(&Text::new(text.to_string(), (mid, y), font))
            .map_err(err)?;
        y += h as i32 + gap;
    }
    Ok(root.split_vertically(y + gap).1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map up to [`FIGURE_CELLS`] a side is drawn from every cell; a
    /// larger one from that many a side, evenly spread and in order, and
    /// each of its cells is drawn as the nearest cell held.
    #[test]
    fn a_large_map_is_drawn_from_evenly_spread_cells() {
        let style = FigureStyle::default();
        assert!(picks(FIGURE_CELLS, &style).is_empty());
        for count in [FIGURE_CELLS + 1, 3000, 20_000, 1 << 40] {
            let p = picks(count, &style);
            assert_eq!(p.len(), FIGURE_CELLS);
            assert!(p.windows(2).all(|w| w[0] < w[1]) && p[FIGURE_CELLS - 1] < count);
            let spacing = count as f64 / FIGURE_CELLS as f64;
            for (j, &c) in p.iter().enumerate() {
                assert!(
                    (c as f64 - (j as f64 + 0.5) * spacing).abs() <= 1.0,
                    "{count}: {j}"
                );
            }
            if count > 100_000 {
                continue;
            }
            let axis = HeatAxis {
                name: "fs".into(),
                start: 0.0,
                end: 1.0,
                count,
                label: None,
                picks: p.clone(),
            };
            for i in 0..count {
                let nearest = p.iter().map(|&c| c.abs_diff(i)).min().unwrap();
                assert_eq!(
                    p[axis.held_index(i)].abs_diff(i),
                    nearest,
                    "cell {i} of {count}"
                );
            }
        }
        let map = Picked::new(3000, 10, &style);
        assert_eq!(map.len(10), FIGURE_CELLS * 10);
        let held = (0..30_000).filter(|&k| map.holds(k)).count();
        assert_eq!(held, FIGURE_CELLS * 10);
    }

    /// RFC 4648's test vectors.
    #[test]
    fn base64_is_rfc_4648s() {
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (plain, coded) in cases {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }
}
