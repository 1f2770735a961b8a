//! A 2-D map's presentation: its table (map.csv: indices, the parameters
//! and the observable columns) and its figures (three continuous heatmaps,
//! the period and regime maps with categorical palettes, with the
//! Lyapunov spectrum the lambda1 and dynamics maps, and for a basin map
//! the attractor labels).

use crate::core::grid::Grid;
use crate::core::model::Params;
use crate::core::observe::{Observables, Regime, LAMBDA_ZERO};
use crate::io::export::WriteError;
use crate::io::plot::{
    legend_names, present, save, FigureStyle, HeatAxis, HeatScale, Heatmap, Marked, Picked,
};
use crate::io::style::{palette, share, significant, symbol, tick};
use crate::io::tiles::MAX_ATTRACTORS;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::RGBColor;
use std::path::Path;

/// A palette as the legend names its classes, code k first.
fn named(palette: &[(&str, RGBColor)]) -> Vec<(String, RGBColor)> {
    palette.iter().map(|(n, c)| (n.to_string(), *c)).collect()
}

/// The period map's classes: none found, 1 to 6, and 7 or more.
pub(crate) const PERIOD_COLOURS: [(&str, RGBColor); 8] = [
    ("none found", palette::BLACK),
    ("period 1", palette::SKY_BLUE),
    ("period 2", palette::BLUE),
    ("period 3", palette::ORANGE),
    ("period 4", palette::GREEN),
    ("period 5", palette::PURPLE),
    ("period 6", palette::VERMILION),
    ("period 7–16", palette::YELLOW),
];

/// The regime map's classes, in [`crate::core::observe::Regime::ALL`] order.
pub(crate) const REGIME_COLOURS: [(&str, RGBColor); 5] = [
    ("no contact", palette::GREY),
    ("slip", palette::BLUE),
    ("stick-slip", palette::ORANGE),
    ("stick", palette::VERMILION),
    ("diverged", palette::BLACK),
];

/// The colour its figure gives each of a categorical column's
/// `categories` (the table's full list, in code order: [`crate::io::table::map_categories`]),
/// as `#rrggbb`; none for a column no figure draws in classes. An
/// attractor label past the palette's eight takes the colour of its
/// remainder.
pub fn class_colours(column: &str, categories: &[String]) -> Option<Vec<String>> {
    let by_code = |palette: &[(&str, RGBColor)]| {
        (categories.len() == palette.len()).then(|| {
            palette
                .iter()
                .map(|(_, c)| crate::io::style::hex(*c))
                .collect()
        })
    };
    match column {
        "regime" => by_code(&REGIME_COLOURS),
        "dynamics" => by_code(&DYNAMICS_COLOURS),
        "attractor" => {
            let labels = &ATTRACTOR_COLOURS[..8];
            let colour = |name: &str| match name {
                "other" => Some(ATTRACTOR_COLOURS[8].1),
                "diverged" => Some(ATTRACTOR_COLOURS[9].1),
                label => Some(labels[label.parse::<usize>().ok()? % labels.len()].1),
            };
            categories
                .iter()
                .map(|c| Some(crate::io::style::hex(colour(c)?)))
                .collect()
        }
        _ => None,
    }
}

/// A figure's subtitle: fs, f0, f1 and omega of `base` in the paper's
/// symbols, those in `swept` aside, and the backlash law.
pub(crate) fn fixed_parameters(
    base: &Params,
    swept: &[&str],
    backlash: crate::core::model::Backlash,
) -> String {
    let fixed: Vec<String> = ["fs", "f0", "f1", "omega"]
        .iter()
        .filter(|n| !swept.contains(n))
        .map(|n| format!("{} = {}", symbol(n), tick(base.get(n).unwrap_or(f64::NAN))))
        .collect();
    format!("{}; {backlash} backlash", fixed.join(", "))
}

/// A map's subtitle: the parameters neither axis sweeps, and the backlash law.
pub(crate) fn subtitle(grid: &Grid, backlash: crate::core::model::Backlash) -> String {
    fixed_parameters(&grid.base, &[&grid.x.name, &grid.y.name], backlash)
}

/// Two instances land on the same attractor when their periods agree and
/// their extrema agree to this relative tolerance (by default).
pub(crate) const ATTRACTOR_TOL: f64 = 1e-2;

/// The attractor an instance of a basin map lands on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Attractor {
    /// The k-th distinct attractor, in the order the map first meets them.
    Label(u32),
    /// More distinct attractors than labels were asked for.
    Other,
    Diverged,
}

impl Attractor {
    pub(crate) fn name(&self) -> String {
        match self {
            Attractor::Label(k) => k.to_string(),
            Attractor::Other => "other".into(),
            Attractor::Diverged => "diverged".into(),
        }
    }
}

/// Labels the attractors of a basin map. An attractor is told by its
/// stroboscopic period (all non-periodic motion counts as one kind) and the
/// box its orbit fills over the window (the extrema of x1, x2 and x3),
/// which does not depend on where on the orbit an instance sits when the
/// window starts: two instances land on the same attractor when their
/// periods agree and every extremum agrees to `tol` (1 + |value|). At most
/// `max` labels are handed out; later attractors are [`Attractor::Other`].
pub(crate) fn attractor_labels(obs: &[Observables], tol: f64, max: usize) -> Vec<Attractor> {
    let mut labeller = Labeller::new(tol, max);
    obs.iter().map(|o| labeller.label(o)).collect()
}

/// The labelling of [`attractor_labels`], one instance at a time in the
/// map's order: the attractors met so far.
pub(crate) struct Labeller {
    tol: f64,
    max: usize,
    seen: Vec<(u32, [f64; 6])>,
}

impl Labeller {
    pub(crate) fn new(tol: f64, max: usize) -> Self {
        Self {
            tol,
            max,
            seen: Vec::new(),
        }
    }

    /// The attractor of the next instance, `o`.
    pub(crate) fn label(&mut self, o: &Observables) -> Attractor {
        if o.flags.diverged {
            return Attractor::Diverged;
        }
        let k = [o.x1_min, o.x1_max, o.x2_min, o.x2_max, o.x3_min, o.x3_max];
        let same = |(period, b): &(u32, [f64; 6])| {
            *period == o.period
                && (0..6).all(|i| (k[i] - b[i]).abs() <= self.tol * (1.0 + b[i].abs()))
        };
        match self.seen.iter().position(same) {
            Some(i) => Attractor::Label(i as u32),
            None if self.seen.len() < self.max => {
                self.seen.push((o.period, k));
                Attractor::Label(self.seen.len() as u32 - 1)
            }
            None => Attractor::Other,
        }
    }
}

/// The attractor map's palette: up to eight labels, then other and
/// diverged (the legend names each by what it is).
pub(crate) const ATTRACTOR_COLOURS: [(&str, RGBColor); 10] = [
    ("0", palette::BLUE),
    ("1", palette::ORANGE),
    ("2", palette::GREEN),
    ("3", palette::VERMILION),
    ("4", palette::PURPLE),
    ("5", palette::SKY_BLUE),
    ("6", palette::YELLOW),
    ("7", RGBColor(140, 90, 60)),
    ("other", palette::GREY),
    ("diverged", palette::BLACK),
];

/// What each attractor of a basin map is, gathered one instance at a
/// time in the map's order: each attractor's first instance and how many
/// land on it, for the legend that names it by what it is.
#[derive(Default)]
pub(crate) struct AttractorTally {
    first: Vec<(Attractor, Observables, usize)>,
    total: usize,
}

impl AttractorTally {
    pub(crate) fn add(&mut self, a: Attractor, o: &Observables) {
        self.total += 1;
        match self.first.iter_mut().find(|f| f.0 == a) {
            Some(f) => f.2 += 1,
            None => self.first.push((a, *o, 1)),
        }
    }

    /// Each attractor as its legend and run.json name it, in code order:
    /// its label, the regime and period of its first instance, and its
    /// share of the map ("0: permanent stick, period 1 (15 %)").
    pub(crate) fn names(&self) -> Vec<String> {
        self.named().into_iter().map(|(_, name)| name).collect()
    }

    /// Each attractor's code in the attractor map and its legend's name,
    /// in code order.
    pub(crate) fn named(&self) -> Vec<(usize, String)> {
        let mut first: Vec<&(Attractor, Observables, usize)> = self.first.iter().collect();
        first.sort_by_key(|f| attractor_code(&f.0));
        first
            .iter()
            .map(|&&(a, ref o, n)| {
                let what = match (a, o.regime) {
                    (Attractor::Diverged, _) => "diverged".to_string(),
                    (Attractor::Other, _) => "other attractors".to_string(),
                    (_, Regime::Stick) => "permanent stick".to_string(),
                    (_, r) => r.name().replace('_', "-"),
                };
                let period = match (a, o.period) {
                    (Attractor::Label(_), 0) => ", no period found".to_string(),
                    (Attractor::Label(_), p) => format!(", period {p}"),
                    _ => String::new(),
                };
                let name = format!("{}: {what}{period} ({})", a.name(), share(n, self.total));
                (attractor_code(&a), name)
            })
            .collect()
    }
}

/// The code of an attractor in the attractor map.
fn attractor_code(a: &Attractor) -> usize {
    match a {
        Attractor::Label(k) => *k as usize,
        Attractor::Other => MAX_ATTRACTORS,
        Attractor::Diverged => MAX_ATTRACTORS + 1,
    }
}

/// The attractor view of a basin map: its labels, each named in the
/// legend by what it is.
fn attractor_view(labels: &[Attractor], tally: &AttractorTally) -> MapView {
    let codes: Vec<f64> = labels.iter().map(|a| attractor_code(a) as f64).collect();
    let mut classes = present(&codes, &named(&ATTRACTOR_COLOURS));
    let names = tally.named();
    for class in &mut classes {
        if let Some((_, name)) = names.iter().find(|(code, _)| *code == class.code) {
            class.name = name.clone();
        }
    }
    MapView {
        stem: "attractor",
        title: "attractors of the basin map".into(),
        values: codes,
        scale: HeatScale::Categories(classes),
    }
}

/// One observable of a map as its figure draws it: the figure's file stem
/// (the observable's column, or the figure's own name), its title, a value
/// or class code per cell (row-major, x fastest), and its colour scale.
pub(crate) struct MapView {
    pub stem: &'static str,
    pub title: String,
    pub values: Vec<f64>,
    pub scale: HeatScale,
}

impl MapView {
    /// The heatmap of the view over `grid`, under `subtitle`.
    pub(crate) fn heatmap(self, grid: &Grid, subtitle: &str) -> Heatmap {
        let (x, y) = heat_axes(grid);
        Heatmap {
            title: self.title,
            subtitle: subtitle.to_string(),
            x,
            y,
            values: self.values,
            scale: self.scale,
            overlay: Vec::new(),
            siblings: Vec::new(),
        }
    }
}

/// The heatmap axes of a grid.
fn heat_axes(grid: &Grid) -> (HeatAxis, HeatAxis) {
    (HeatAxis::of(&grid.x, None), HeatAxis::of(&grid.y, None))
}

/// The regime view of a map.
fn regime_view(obs: &[Observables]) -> MapView {
    let regimes: Vec<f64> = obs.iter().map(|o| o.regime.code() as f64).collect();
    let classes = present(&regimes, &named(&REGIME_COLOURS));
    MapView {
        stem: "regime",
        title: "regime".into(),
        values: regimes,
        scale: HeatScale::Categories(classes),
    }
}

/// The regime map of a grid as `stem`, with `overlay`'s points on top, each
/// kind by its mark; the
/// file's name if it was drawn within its budget.
pub(crate) fn draw_regime(
    stem: &Path,
    grid: &Grid,
    obs: &[Observables],
    (title, subtitle): (&str, &str),
    overlay: &[Marked],
    style: &FigureStyle,
) -> Result<Option<String>, WriteError> {
    let view = MapView {
        title: title.to_string(),
        ..regime_view(obs)
    };
    let figure = Heatmap {
        overlay: overlay.to_vec(),
        ..view.heatmap(grid, subtitle)
    };
    save(stem, style, figure)
}

/// The classes of a count per period (stick entries, crossings): the
/// whole numbers, and the spans between them, up to `top` and beyond;
/// the class of each value. A count per period is mostly 0, 1 or 2, so a
/// stepped legend tells them apart where a continuous bar would not.
fn per_period_classes(values: &[f64]) -> (Vec<f64>, Vec<(String, RGBColor)>) {
    const TOP: usize = 4;
    let class = |v: f64| -> f64 {
        if !v.is_finite() {
            return f64::NAN;
        }
        let whole = v.round();
        if (v - whole).abs() < 1e-9 {
            (2.0 * whole).min(2.0 * TOP as f64 + 1.0)
        } else {
            (2.0 * v.floor() + 1.0).min(2.0 * TOP as f64 + 1.0)
        }
    };
    let names: Vec<String> = (0..=2 * TOP + 1)
        .map(|k| match k {
            k if k == 2 * TOP + 1 => format!("over {TOP}"),
            k if k % 2 == 0 => tick((k / 2) as f64),
            k => format!("{} to {}", k / 2, k / 2 + 1),
        })
        .collect();
    let codes: Vec<f64> = values.iter().map(|&v| class(v)).collect();
    // Viridis spread over the classes up to the highest that occurs.
    let top = codes
        .iter()
        .filter(|c| c.is_finite())
        .fold(1.0, |m: f64, &c| m.max(c));
    let palette = names
        .into_iter()
        .enumerate()
        .map(|(k, name)| (name, ViridisRGB::get_color((k as f64 / top).min(1.0))))
        .collect();
    (codes, palette)
}

/// The views of a map's figures, in drawing order: duty, the stick
/// entries and crossings per period, the period and the regime; with the
/// Lyapunov spectrum λ₁ and the dynamics; for a basin map (its `labels`)
/// the attractors.
pub(crate) fn figure_views(
    obs: &[Observables],
    labels: Option<(&[Attractor], &AttractorTally)>,
) -> Vec<MapView> {
    let mut views = vec![MapView {
        stem: "duty",
        title: "duty: the share of the window in stick".into(),
        values: obs.iter().map(|o| o.duty).collect(),
        scale: HeatScale::Continuous {
            label: "duty".into(),
            lo: 0.0,
            hi: 1.0,
        },
    }];
    type PerPeriod = (&'static str, &'static str, fn(&Observables) -> f64);
    let counts: [PerPeriod; 2] = [
        (
            "stick_per_period",
            "stick entries per forcing period",
            |o| o.stick_per_period,
        ),
        (
            "cross_per_period",
            "crossings of Σ per forcing period",
            |o| o.cross_per_period,
        ),
    ];
    for (stem, title, f) in counts {
        let values: Vec<f64> = obs.iter().map(f).collect();
        let (codes, palette) = per_period_classes(&values);
        let classes = present(&codes, &palette);
        views.push(MapView {
            stem,
            title: title.into(),
            values: codes,
            scale: HeatScale::Categories(classes),
        });
    }
    // Periods are categories: a continuous scale would hide 0 next to 1.
    let periods: Vec<f64> = obs
        .iter()
        .map(|o| (o.period as usize).min(PERIOD_COLOURS.len() - 1) as f64)
        .collect();
    let classes = present(&periods, &named(&PERIOD_COLOURS));
    views.push(MapView {
        stem: "period",
        title: "stroboscopic period (k ≤ 16)".into(),
        values: periods,
        scale: HeatScale::Categories(classes),
    });
    views.push(regime_view(obs));
    if obs.first().is_some_and(|o| o.lyapunov.is_some()) {
        views.extend(lyapunov_views(obs));
    }
    views.extend(labels.map(|(l, tally)| attractor_view(l, tally)));
    views
}

/// The title of a column's view: its name in words.
pub(crate) fn column_title(stem: &str) -> String {
    stem.replace('_', " ")
}

/// The view of a column no figure draws (`x1_max`, `lyap2`): Viridis
/// over the range of its finite values.
pub(crate) fn column_view(stem: &'static str, values: Vec<f64>) -> MapView {
    let finite = values.iter().filter(|v| v.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, |m, &v| m.min(v));
    let hi = finite.fold(f64::NEG_INFINITY, |m, &v| m.max(v));
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 1.0) };
    MapView {
        stem,
        title: column_title(stem),
        values,
        scale: HeatScale::Continuous {
            label: stem.into(),
            lo,
            hi,
        },
    }
}

/// Draws the five heatmaps of a map into `dir` (seven with the Lyapunov
/// spectrum, six more with a basin map's attractor `labels`), each key as
/// wide as the widest legend among them, so that their maps line up;
/// returns the names of those drawn within their budget.
pub(crate) fn draw_maps(
    dir: &Path,
    grid: &Grid,
    drawn: &Drawn,
    subtitle: &str,
    style: &FigureStyle,
) -> Result<Vec<String>, WriteError> {
    let labels = drawn.labels.as_deref().map(|l| (l, &drawn.tally));
    let views = figure_views(&drawn.obs, labels);
    let siblings = legend_names(views.iter().map(|v| &v.scale));
    let mut files = Vec::new();
    for view in views {
        let stem = dir.join(view.stem);
        let figure = Heatmap {
            siblings: siblings.clone(),
            ..drawn.picked(view.heatmap(grid, subtitle))
        };
        files.extend(save(&stem, style, figure)?);
    }
    Ok(files)
}

/// The cells of a map its figures are drawn from, gathered one instance
/// at a time in the map's order: every cell of a map up to
/// [`crate::io::plot::FIGURE_CELLS`] a side, else that many a side evenly
/// spread ([`crate::io::plot::picks`]), so that a map larger than memory
/// draws from as many cells as its figures have pixels. A basin map's
/// labels are those of the cells drawn, its legend's names (and shares)
/// the whole map's.
pub(crate) struct Drawn {
    picked: Picked,
    pub(crate) obs: Vec<Observables>,
    pub(crate) labels: Option<Vec<Attractor>>,
    pub(crate) tally: AttractorTally,
}

impl Drawn {
    /// For a map of `grid`'s cells in figures `style` draws, a basin map
    /// if `basin`.
    pub(crate) fn new(grid: &Grid, style: &FigureStyle, basin: bool) -> Self {
        Self {
            picked: Picked::new(grid.x.count, grid.y.count, style),
            obs: Vec::new(),
            labels: basin.then(Vec::new),
            tally: AttractorTally::default(),
        }
    }

    /// Every cell of the map, its attractor labels `labels`.
    pub(crate) fn whole(obs: Vec<Observables>, labels: Option<Vec<Attractor>>) -> Self {
        let mut tally = AttractorTally::default();
        for (a, o) in labels.iter().flatten().zip(&obs) {
            tally.add(*a, o);
        }
        Self {
            picked: Picked::all(),
            obs,
            labels,
            tally,
        }
    }

    /// Hears cell `k` (the next in the map's order), on attractor `label`
    /// of a basin map.
    pub(crate) fn add(&mut self, k: usize, o: &Observables, label: Option<Attractor>) {
        if let Some(a) = label {
            self.tally.add(a, o);
        }
        if self.picked.holds(k) {
            self.obs.push(*o);
            if let (Some(labels), Some(a)) = (self.labels.as_mut(), label) {
                labels.push(a);
            }
        }
    }

    /// `figure` drawn from the cells held.
    pub(crate) fn picked(&self, figure: Heatmap) -> Heatmap {
        self.picked.heatmap(figure)
    }
}

/// The dynamics map's classes, in [`crate::core::spectrum::Dynamics::NAMES`] order.
pub(crate) const DYNAMICS_COLOURS: [(&str, RGBColor); 5] = [
    ("periodic, k ≤ 16", palette::BLUE),
    ("longer period", palette::ORANGE),
    ("quasi-periodic", palette::GREEN),
    ("chaotic", palette::VERMILION),
    ("diverged", palette::BLACK),
];

/// The colour scale of a λ₁ map in `unit`: its sign first
/// ([`HeatScale::Signed`]). The negative side reaches to the 99th
/// percentile of the negative values' sizes (a few strongly attracting
/// cells would wash out the rest; those beyond take the end's colour, and
/// the label says how many there are); the positive side to the largest
/// positive value, so that the chaotic cells take the whole warm side.
pub(crate) fn lyapunov_scale(lambda1: &[f64], unit: &str) -> HeatScale {
    let finite: Vec<f64> = lambda1.iter().copied().filter(|v| v.is_finite()).collect();
    let mut sizes: Vec<f64> = finite.iter().filter(|&&v| v < 0.0).map(|v| -v).collect();
    sizes.sort_by(f64::total_cmp);
    let limit = sizes
        .get((sizes.len() as f64 * 0.99) as usize)
        .or(sizes.last())
        .map_or(LAMBDA_ZERO, |&v| v.max(LAMBDA_ZERO));
    let hi = finite
        .iter()
        .fold(0.0f64, |m, &v| m.max(v))
        .max(LAMBDA_ZERO);
    let beyond = sizes.iter().filter(|&&v| v > limit).count();
    let mut label = format!(
        "λ₁ ({unit}), −{} to +{}",
        significant(limit, 3),
        significant(hi, 3)
    );
    if beyond > 0 {
        label += &format!("; {} below", share(beyond, finite.len()));
    }
    HeatScale::Signed {
        label,
        lo: -limit,
        hi,
    }
}

/// The λ₁ view, on a scale of its sign ([`lyapunov_scale`]), and the
/// dynamics view.
pub(crate) fn lyapunov_views(obs: &[Observables]) -> [MapView; 2] {
    let lambda1: Vec<f64> = obs.iter().map(|o| o.exponent(0)).collect();
    let scale = lyapunov_scale(&lambda1, "1/s");
    let kinds: Vec<f64> = obs
        .iter()
        .map(|o| o.dynamics().map_or(f64::NAN, |d| d.code() as f64))
        .collect();
    let classes = present(&kinds, &named(&DYNAMICS_COLOURS));
    [
        MapView {
            stem: "lyapunov",
            title: "largest Lyapunov exponent λ₁".into(),
            values: lambda1,
            scale,
        },
        MapView {
            stem: "dynamics",
            title: "dynamics, from the period detector and λ₁".into(),
            values: kinds,
            scale: HeatScale::Categories(classes),
        },
    ]
}

/// An orbit of `period` whose x1 peaks at `x1_max`, for the tests that
/// tell attractors apart.
#[cfg(test)]
pub(crate) fn orbit(period: u32, x1_max: f64) -> Observables {
    Observables {
        duty: 0.5,
        stick_per_period: 1.0,
        cross_per_period: 0.0,
        period,
        regime: Regime::StickSlip,
        x1_min: -1.0,
        x1_max,
        x2_min: 9.0,
        x2_max: 10.0,
        x3_min: 8.0,
        x3_max: 10.0,
        flags: crate::core::observe::Flags::default(),
        lyapunov: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attractors_are_told_by_period_and_extrema() {
        let mut diverged = orbit(0, 1.0);
        diverged.flags.diverged = true;
        let obs = [
            orbit(1, 1.0),
            orbit(1, 1.0 + 1e-4), // the same orbit, seen from another start
            orbit(2, 1.0),        // same box, another period
            orbit(1, 1.5),        // another box
            diverged,
            orbit(0, 3.0),
        ];
        let labels = attractor_labels(&obs, 1e-3, 3);
        use Attractor::*;
        assert_eq!(
            labels,
            [Label(0), Label(0), Label(1), Label(2), Diverged, Other]
        );
        // A looser tolerance merges the two boxes of period 1.
        assert_eq!(attractor_labels(&obs, 0.5, 8)[3], Label(0));
    }
}
