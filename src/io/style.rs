//! The one figure style every figure is drawn in: the paper's symbols and
//! units for the names a figure shows, type sizes for a journal column, a
//! colour-blind-safe palette, tick text, and the diverging colour scale.

use crate::core::parse::ParseError;
use plotters::style::RGBColor;
use serde::Serialize;

/// What a figure is written as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum FigureFormat {
    /// A bitmap.
    #[default]
    Png,
    /// A vector figure whose text stays text (editable, searchable); a
    /// heatmap's cells are embedded in it as one image.
    Svg,
}

impl FigureFormat {
    pub(crate) fn extension(self) -> &'static str {
        match self {
            FigureFormat::Png => "png",
            FigureFormat::Svg => "svg",
        }
    }
}

/// How figures are drawn: their format and their width. A figure is
/// laid out for printing at [`FigureStyle::DPI`], so its type has the same
/// size in print whatever the width: tick labels are 8 pt, axis labels 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FigureStyle {
    pub format: FigureFormat,
    /// The width in pixels (3.5 in, a journal column, by default).
    pub width_px: u32,
}

impl Default for FigureStyle {
    fn default() -> Self {
        Self {
            format: FigureFormat::Png,
            width_px: 1050,
        }
    }
}

impl FigureStyle {
    /// Pixels per inch in print.
    pub const DPI: f64 = 300.0;
    /// The widths searched for the narrowest figure that lays out (1 in),
    /// and the widest figure (40 in), in pixels.
    pub const WIDTHS: (u32, u32) = (300, 12_000);

    /// `points` (1/72 in) in pixels.
    pub(crate) fn pt(&self, points: f64) -> u32 {
        (points * Self::DPI / 72.0).round() as u32
    }

    /// A width as `3.5in` (inches in print) or `1050px`, from the
    /// narrowest a figure can be laid out in ([`narrowest`])
    /// to the widest of [`FigureStyle::WIDTHS`].
    pub fn parse_width(text: &str) -> Result<u32, ParseError> {
        let t = text.trim();
        let bad = |form| ParseError::Form {
            text: text.to_string(),
            form,
        };
        let px = if let Some(inches) = t.strip_suffix("in") {
            inches
                .trim()
                .parse::<f64>()
                .map_err(|_| bad("a width like 3.5in or 1050px"))?
                * Self::DPI
        } else if let Some(pixels) = t.strip_suffix("px") {
            pixels
                .trim()
                .parse::<f64>()
                .map_err(|_| bad("a width like 3.5in or 1050px"))?
        } else if t.parse::<f64>().is_ok() {
            return Err(bad(
                "a width with its unit: inches in print (3.5in) or pixels (1050px)",
            ));
        } else {
            return Err(bad("a width like 3.5in or 1050px"));
        };
        let (lo, hi) = (narrowest(), Self::WIDTHS.1);
        if !(px.is_finite() && px.round() >= lo as f64 && px <= hi as f64) {
            return Err(ParseError::Width {
                text: text.to_string(),
                lo_in: lo as f64 / Self::DPI,
                lo,
                hi_in: hi as f64 / Self::DPI,
                hi,
            });
        }
        Ok(px.round() as u32)
    }
}

/// The key's share of a heat map `width` wide whose key wants `wanted`:
/// within a fifth and a half of the width (a legend entry too long for it
/// wraps).
pub(crate) fn key_width(width: u32, wanted: u32) -> u32 {
    wanted.clamp(width / 5, width / 2)
}

/// The widths, in pixels, of a heat map's cells and of its colour bar in
/// a figure `style.width_px` wide, as [`crate::io::plot::Heatmap`] lays them out.
pub(crate) fn heat_layout(style: &FigureStyle) -> (u32, u32) {
    let width = style.width_px;
    let key = key_width(width, style.pt(80.0));
    let map = (width - key).saturating_sub(2 * style.pt(6.0) + style.pt(30.0));
    let bar = key.saturating_sub(style.pt(40.0) + style.pt(30.0));
    (map, bar)
}

/// The narrowest figure, in pixels, whose heat map is at least an inch
/// wide in print and whose colour bar at least 8 pt: narrower, the type
/// (the same size in print at every width) leaves the data no room.
pub(crate) fn narrowest() -> u32 {
    let (lo, hi) = FigureStyle::WIDTHS;
    (lo..=hi)
        .find(|&w| {
            let style = FigureStyle {
                width_px: w,
                ..FigureStyle::default()
            };
            let (map, bar) = heat_layout(&style);
            map as f64 >= FigureStyle::DPI && bar >= style.pt(8.0)
        })
        .unwrap_or(hi)
}

/// The paper's symbol of a parameter, state component, observable or
/// function named as the code names it (`fs` is fₛ, `x1_0` is x₁(0),
/// `lyap1` is λ₁); a name without one is returned as it is.
pub(crate) fn symbol(name: &str) -> String {
    let fixed = match name {
        "alpha" => "α",
        "omega" => "ω",
        "mu1" => "μ₁",
        "mu2" => "μ₂",
        "rl" => "Rₗ",
        "fs" => "fₛ",
        "K1" => "K₁",
        "K2" => "K₂",
        "lyap1" | "lambda1" => "λ₁",
        "lyap2" => "λ₂",
        "lyap3" => "λ₃",
        _ => "",
    };
    if !fixed.is_empty() {
        return fixed.to_string();
    }
    // x1_0: a state component at t = 0; f0, k1, c3, x2: a letter and a digit.
    if let Some(component) = name.strip_suffix("_0") {
        if component.len() == 2 && component.starts_with('x') {
            return format!("{}(0)", symbol(component));
        }
    }
    let mut chars = name.chars();
    match (chars.next(), chars.next(), chars.next()) {
        (Some(letter @ ('f' | 'k' | 'c' | 'x')), Some(d), None) if d.is_ascii_digit() => {
            format!("{letter}{}", subscript(d))
        }
        _ => name.to_string(),
    }
}

/// The subscript form of a digit.
fn subscript(d: char) -> char {
    char::from_u32('₀' as u32 + d.to_digit(10).unwrap_or(0)).unwrap_or(d)
}

/// The unit of a parameter (the model's dimensions, as the book's model
/// page gives them; the time unit is the model's, so 1/s here is per unit
/// time), or of a state component: x₁, the relative angle in units of the
/// half backlash, has none.
pub(crate) fn unit(name: &str) -> Option<&'static str> {
    Some(match name {
        "alpha" => "1/rad",
        "k1" | "k2" | "f0" | "f1" | "fs" => "1/s²",
        "c1" | "c2" | "c3" | "c4" => "1/s",
        "mu1" => "rad/(m·s)",
        "mu2" => "rad·s/m³",
        "rl" => "m",
        "v" => "m/s",
        "omega" | "x2" | "x3" | "x2_0" | "x3_0" => "rad/s",
        "lyap1" | "lyap2" | "lyap3" | "lambda1" => "1/s",
        "t" => "s",
        _ => return None,
    })
}

/// An axis label: the symbol, with the unit in parentheses where there is one.
/// A column's CF-style attributes: its `long_name` (its symbol, and in
/// words what it is where its name does not say) and its `units` where
/// it has one (an extremum or start of a state has the state's).
pub fn column_attrs(name: &str) -> (String, Option<&'static str>) {
    let state = name
        .strip_suffix("_max")
        .or_else(|| name.strip_suffix("_min"))
        .unwrap_or(name);
    let words = match name {
        "duty" => Some("share of the window in stick"),
        "stick_per_period" => Some("stick entries per period"),
        "cross_per_period" => Some("crossings of Σ per period"),
        "period" => Some("period of the stroboscopic map (0: none found)"),
        "regime" => Some("regime over the window"),
        "dynamics" => Some("dynamics class of the Lyapunov spectrum"),
        "attractor" => Some("attractor label of the basin map"),
        _ => None,
    };
    let long = match words {
        Some(w) => w.to_string(),
        None if state != name => format!(
            "{} of {} over the window",
            if name.ends_with("_max") {
                "largest"
            } else {
                "smallest"
            },
            symbol(state)
        ),
        None => symbol(name),
    };
    (long, unit(state))
}

pub(crate) fn label(name: &str) -> String {
    match unit(name) {
        Some(u) => format!("{} ({u})", symbol(name)),
        None => symbol(name),
    }
}

/// A tick's text: the shortest that tells ticks 10⁻⁹ of the range apart,
/// with a true minus sign, and never "-0".
pub(crate) fn tick(v: f64) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        // A direction a sliding entry removed: −∞, not "-infe0".
        return if v > 0.0 { "∞" } else { "−∞" }.into();
    }
    if v == 0.0 || v.abs() < 1e-12 {
        return "0".into();
    }
    let text = if v.abs() >= 1e5 || v.abs() < 1e-3 {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        format!("{m}e{e}")
    } else {
        let s = format!("{v:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    text.replace('-', "−")
}

/// A table's cell as text: a real in full (−∞ and NaN as symbols), any
/// other as CSV writes it.
pub(crate) fn tick_or_text(cell: crate::core::observe::Cell<'_>) -> String {
    match cell {
        crate::core::observe::Cell::Real(v) if !v.is_finite() => tick(v),
        cell => crate::io::export::cell_text(cell),
    }
}

/// `v` to `digits` significant digits, as [`tick`] writes it.
pub(crate) fn significant(v: f64, digits: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return tick(v);
    }
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    tick((v * scale).round() / scale)
}

/// A share as a percentage, to two significant figures at least.
pub(crate) fn share(count: usize, total: usize) -> String {
    let p = 100.0 * count as f64 / total.max(1) as f64;
    if p >= 9.95 || p == 0.0 {
        format!("{p:.0} %")
    } else if p >= 0.095 {
        format!("{p:.1} %")
    } else {
        "< 0.1 %".into()
    }
}

/// The qualitative palette (Okabe and Ito's, safe for every common colour
/// vision deficiency): black, orange, sky blue, bluish green, yellow,
/// blue, vermilion, reddish purple, and a grey.
/// A colour as CSS and matplotlib write it: `#rrggbb`.
pub fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

pub(crate) mod palette {
    use plotters::style::RGBColor;
    pub(crate) const BLACK: RGBColor = RGBColor(0, 0, 0);
    pub(crate) const ORANGE: RGBColor = RGBColor(230, 159, 0);
    pub(crate) const SKY_BLUE: RGBColor = RGBColor(86, 180, 233);
    pub(crate) const GREEN: RGBColor = RGBColor(0, 158, 115);
    pub(crate) const YELLOW: RGBColor = RGBColor(240, 228, 66);
    pub(crate) const BLUE: RGBColor = RGBColor(0, 114, 178);
    pub(crate) const VERMILION: RGBColor = RGBColor(213, 94, 0);
    pub(crate) const PURPLE: RGBColor = RGBColor(204, 121, 167);
    pub(crate) const GREY: RGBColor = RGBColor(187, 187, 187);
}

/// The shading of stick (sliding) intervals on a time history and in its
/// legend: the palette's orange at this opacity over the page, which
/// tells it from the page at a glance and keeps the lines over it legible.
pub(crate) const STICK_SHADE: (RGBColor, f64) = (palette::ORANGE, 0.4);

/// Moreland's cool-to-warm diverging map at `t` in [-1, 1]: blue at -1,
/// a light grey at 0, red at 1, interpolated in the Msh space (polar
/// CIELAB) so that the lightness changes evenly from each end to the middle.
pub(crate) fn diverging(t: f64) -> RGBColor {
    // The ends, as Moreland gives them, and the white point in Msh.
    const COOL: [f64; 3] = [80.0154, 1.0797, -1.1002];
    const WARM: [f64; 3] = [80.0154, 1.0798, 0.5000];
    const MID_M: f64 = 88.0;
    let t = t.clamp(-1.0, 1.0);
    let (end, s) = if t < 0.0 { (COOL, -t) } else { (WARM, t) };
    let mid = [MID_M, 0.0, end[2]];
    let msh = [
        mid[0] + (end[0] - mid[0]) * s,
        mid[1] + (end[1] - mid[1]) * s,
        end[2],
    ];
    let (l, a, b) = (
        msh[0] * msh[1].cos(),
        msh[0] * msh[1].sin() * msh[2].cos(),
        msh[0] * msh[1].sin() * msh[2].sin(),
    );
    lab_to_srgb(l, a, b)
}

/// CIELAB (D65) to sRGB, clipped to the gamut.
fn lab_to_srgb(l: f64, a: f64, b: f64) -> RGBColor {
    let f = |t: f64| {
        if t > 6.0 / 29.0 {
            t * t * t
        } else {
            3.0 * (6.0f64 / 29.0).powi(2) * (t - 4.0 / 29.0)
        }
    };
    let fy = (l + 16.0) / 116.0;
    let (x, y, z) = (
        0.950_47 * f(fy + a / 500.0),
        f(fy),
        1.088_83 * f(fy - b / 200.0),
    );
    let linear = [
        3.240_6 * x - 1.537_2 * y - 0.498_6 * z,
        -0.968_9 * x + 1.875_8 * y + 0.041_5 * z,
        0.055_7 * x - 0.204_0 * y + 1.057_0 * z,
    ];
    let gamma = |c: f64| {
        let c = c.clamp(0.0, 1.0);
        let v = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (v * 255.0).round() as u8
    };
    RGBColor(gamma(linear[0]), gamma(linear[1]), gamma(linear[2]))
}

/// An sRGB colour in CIELAB (D65).
#[cfg(test)]
fn srgb_to_lab(c: RGBColor) -> [f64; 3] {
    let lin = |v: u8| {
        let v = v as f64 / 255.0;
        if v <= 0.040_45 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    let (r, g, b) = (lin(c.0), lin(c.1), lin(c.2));
    let x = (0.412_4 * r + 0.357_6 * g + 0.180_5 * b) / 0.950_47;
    let y = 0.212_6 * r + 0.715_2 * g + 0.072_2 * b;
    let z = (0.019_3 * r + 0.119_2 * g + 0.950_5 * b) / 1.088_83;
    let f = |t: f64| {
        if t > (6.0f64 / 29.0).powi(3) {
            t.cbrt()
        } else {
            t / (3.0 * (6.0f64 / 29.0).powi(2)) + 4.0 / 29.0
        }
    };
    [
        116.0 * f(y) - 16.0,
        500.0 * (f(x) - f(y)),
        200.0 * (f(y) - f(z)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stick_shading_stands_out_from_the_page() {
        // The shading over white, as the figures paint it: far enough from
        // the page to be seen at a glance (the old light orange at 0.45
        // was 66 from white in RGB), and far from every line colour
        // drawn over it.
        let (c, a) = STICK_SHADE;
        let over_white = |v: u8| 255.0 - a * (255.0 - v as f64);
        let shade = [over_white(c.0), over_white(c.1), over_white(c.2)];
        let distance = |p: [f64; 3], q: [f64; 3]| {
            p.iter()
                .zip(q)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!(distance(shade, [255.0; 3]) > 90.0, "{shade:?}");
        for line in [palette::BLUE, palette::BLACK, palette::VERMILION] {
            let l = [line.0 as f64, line.1 as f64, line.2 as f64];
            assert!(distance(shade, l) > 90.0, "{shade:?} against {l:?}");
        }
    }

    #[test]
    fn names_become_the_papers_symbols() {
        let cases = [
            ("fs", "fₛ"),
            ("f0", "f₀"),
            ("f1", "f₁"),
            ("omega", "ω"),
            ("x1", "x₁"),
            ("x2_0", "x₂(0)"),
            ("lyap1", "λ₁"),
            ("K1", "K₁"),
            ("c4", "c₄"),
            ("v", "v"),
            ("duty", "duty"),
        ];
        for (name, s) in cases {
            assert_eq!(symbol(name), s, "{name}");
        }
        assert_eq!(label("fs"), "fₛ (1/s²)");
        assert_eq!(label("duty"), "duty");
    }

    /// Every unit a figure writes is the one the book's model page gives:
    /// each parameter's dimension in its table, and the states' in its
    /// text (x₁ dimensionless, x₂ and x₃ angular speeds).
    #[test]
    fn units_are_the_model_pages() {
        let page = include_str!("../../docs/model.md");
        let mut rows = 0;
        for line in page.lines().filter(|l| l.starts_with("| `")) {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let (name, dimension) = (cells[1].trim_matches('`'), cells[4]);
            assert_eq!(unit(name), Some(dimension), "{name}");
            rows += 1;
        }
        assert_eq!(rows, 15, "the model page's parameter table");
        assert!(page.contains("x₁ is dimensionless, x₂ and x₃ are angular"));
        assert_eq!(unit("x1"), None);
        assert_eq!(unit("x1_0"), None);
        assert_eq!(label("x1"), "x₁");
        for x in ["x2", "x3", "x2_0", "x3_0"] {
            assert_eq!(unit(x), Some("rad/s"), "{x}");
        }
    }

    #[test]
    fn ticks_never_read_minus_zero() {
        for v in [0.0, -0.0, -1e-15, 1e-13] {
            assert_eq!(tick(v), "0");
        }
        assert_eq!(tick(-0.5), "−0.5");
        assert_eq!(tick(2.0), "2");
        assert_eq!(tick(0.125), "0.125");
        assert_eq!(tick(-1.5e-4), "−1.5e−4");
        assert_eq!(tick(2.5e6), "2.5e6");
        assert_eq!(significant(3.808169, 3), "3.81");
        assert_eq!(significant(-0.0123456, 2), "−0.012");
    }

    /// A spectrum's removed direction reads −∞ on the page and in
    /// figures, not "−infe0".
    #[test]
    fn non_finite_values_read_as_their_symbols() {
        assert_eq!(significant(f64::NEG_INFINITY, 4), "−∞");
        assert_eq!(tick(f64::INFINITY), "∞");
        assert_eq!(significant(f64::NAN, 3), "NaN");
    }

    #[test]
    fn the_diverging_map_is_symmetric_and_perceptually_even() {
        let lab: Vec<[f64; 3]> = (-20..=20)
            .map(|k| srgb_to_lab(diverging(k as f64 / 20.0)))
            .collect();
        for k in 0..20 {
            // Lightness rises strictly from each end to the middle ...
            assert!(lab[k][0] < lab[k + 1][0] && lab[40 - k][0] < lab[39 - k][0]);
            // ... and the two sides match, to a unit of L*.
            assert!((lab[k][0] - lab[40 - k][0]).abs() < 1.0, "{k}");
        }
        // Equal steps of the value are near-equal colour differences
        // (CIE76 ΔE), on each side.
        let steps: Vec<f64> = lab
            .windows(2)
            .map(|w| {
                (0..3)
                    .map(|i| (w[1][i] - w[0][i]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let (lo, hi) = steps
            .iter()
            .fold((f64::MAX, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
        assert!(hi < 1.6 * lo, "uneven colour steps {steps:?}");
        // The ends are blue and red, the middle a light neutral.
        let (cool, mid, warm) = (diverging(-1.0), diverging(0.0), diverging(1.0));
        assert!(cool.2 > cool.0 && warm.0 > warm.2);
        let m = srgb_to_lab(mid);
        assert!(m[0] > 85.0 && m[1].hypot(m[2]) < 3.0, "{m:?}");
    }

    #[test]
    fn widths_are_inches_or_pixels() {
        assert_eq!(FigureStyle::parse_width("3.5in"), Ok(1050));
        assert_eq!(FigureStyle::parse_width("1100px"), Ok(1100));
        // A bare number names no unit, and says so.
        let bare = FigureStyle::parse_width("3.5").unwrap_err().to_string();
        assert!(bare.contains("with its unit"), "{bare}");
        for bad in ["wide", "0.5in", "2in", "300px", "20000px", "nan", "", "800"] {
            assert!(FigureStyle::parse_width(bad).is_err(), "{bad}");
        }
        // The narrowest width is the first whose map is an inch wide in
        // print and whose colour bar is 8 pt, as the heat map lays them out.
        let lo = narrowest();
        let at = |w: u32| {
            let style = FigureStyle {
                width_px: w,
                ..FigureStyle::default()
            };
            let (map, bar) = heat_layout(&style);
            map >= 300 && bar >= style.pt(8.0)
        };
        assert!(at(lo) && !at(lo - 1), "{lo}");
        assert_eq!(FigureStyle::parse_width(&format!("{lo}px")), Ok(lo));
        let narrow = FigureStyle::parse_width(&format!("{}px", lo - 1))
            .unwrap_err()
            .to_string();
        assert!(narrow.contains(&format!("({lo}px)")), "{narrow}");
        assert_eq!(FigureStyle::default().pt(8.0), 33);
    }

    #[test]
    fn shares_read_as_percentages() {
        assert_eq!(share(15, 100), "15 %");
        assert_eq!(share(1, 300), "0.3 %");
        assert_eq!(share(1, 100_000), "< 0.1 %");
    }
}
