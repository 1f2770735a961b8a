//! The figure style, read back from the figures as SVG: every SVG parses
//! as XML with its labels as text, legends list exactly the classes that
//! occur (with their shares, counted here from the table), the λ₁ scale is
//! symmetric, no tick reads "-0", and a basin map's legend says what each
//! attractor is.

use crate::common;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Runs slidemap with `args`, SVG figures, into `out`.
fn svg_run(args: &[&str], out: &Path) {
    let o = common::slidemap()
        .args(args)
        .args(["--figure-format", "svg", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Every text of an SVG, in document order; panics unless it parses as XML.
fn texts(path: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&svg)
        .unwrap_or_else(|e| panic!("{} is not XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .map(|n| n.text().unwrap_or_default().trim().to_string())
        .collect()
}

/// The SVG figures of a folder.
fn svgs(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut found: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .collect();
    found.sort();
    found
}

/// Counts of `column`'s values in a map.csv.
fn counts(csv: &Path, column: &str) -> (BTreeMap<String, usize>, usize) {
    let mut r = csv::Reader::from_path(csv).unwrap();
    let k = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == column)
        .unwrap();
    let mut out = BTreeMap::new();
    let mut total = 0;
    for row in r.records() {
        *out.entry(row.unwrap()[k].to_string()).or_insert(0) += 1;
        total += 1;
    }
    (out, total)
}

/// A share as the legends write it, computed here.
fn share(n: usize, total: usize) -> String {
    let p = 100.0 * n as f64 / total as f64;
    if p >= 9.95 {
        format!("{p:.0} %")
    } else if p >= 0.095 {
        format!("{p:.1} %")
    } else {
        "< 0.1 %".into()
    }
}

/// Whether a text is a tick that reads minus zero.
fn minus_zero(t: &str) -> bool {
    let t = t.trim();
    (t.starts_with('-') || t.starts_with('−'))
        && t[t.char_indices().nth(1).map_or(t.len(), |c| c.0)..]
            .chars()
            .all(|c| c == '0' || c == '.')
        && t.chars().count() > 1
}

#[test]
fn map_figures_as_svg_are_text_and_honest() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    svg_run(
        &[
            "sweep",
            "--x",
            "fs=1.5:3:24",
            "--y",
            "f0=2:3.5:16",
            "--lyapunov",
            "--transient",
            "40",
            "--window",
            "20",
            "--format",
            "csv",
            "--backend",
            "cpu",
        ],
        &out,
    );
    let files = svgs(&out);
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "cross_per_period.svg",
        "duty.svg",
        "dynamics.svg",
        "lyapunov.svg",
        "period.svg",
        "regime.svg",
        "stick_per_period.svg",
    ] {
        assert!(names.iter().any(|n| n == want), "no {want} in {names:?}");
    }
    for f in &files {
        let t = texts(f);
        // The axes in the paper's symbols, with units, as text.
        assert!(t.iter().any(|s| s == "fₛ (1/s²)"), "{}: {t:?}", f.display());
        assert!(t.iter().any(|s| s == "f₀ (1/s²)"), "{}: {t:?}", f.display());
        assert!(!t.iter().any(|s| minus_zero(s)), "{}: {t:?}", f.display());
    }
    // The regime legend: exactly the regimes of the table, with their shares.
    let (regimes, total) = counts(&out.join("map.csv"), "regime");
    let label = |r: &str| match r {
        "no_contact" => "no contact".to_string(),
        "stick_slip" => "stick-slip".to_string(),
        r => r.to_string(),
    };
    let want: BTreeSet<String> = regimes
        .iter()
        .map(|(r, &n)| format!("{} ({})", label(r), share(n, total)))
        .collect();
    let legend: BTreeSet<String> = texts(&out.join("regime.svg"))
        .into_iter()
        .filter(|s| s.ends_with("%)"))
        .collect();
    assert_eq!(legend, want);
    assert!(!regimes.contains_key("diverged"));
    assert!(!texts(&out.join("regime.svg"))
        .iter()
        .any(|s| s.contains("diverged")));
    // λ₁ on a scale of its sign, both ends computed here: the 99th
    // percentile of the negative values' sizes, and the largest value.
    let mut r = csv::Reader::from_path(out.join("map.csv")).unwrap();
    let k = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "lyap1")
        .unwrap();
    let values: Vec<f64> = r
        .records()
        .map(|row| row.unwrap()[k].parse::<f64>().unwrap())
        .filter(|v| v.is_finite())
        .collect();
    let mut sizes: Vec<f64> = values.iter().filter(|v| **v < 0.0).map(|v| -v).collect();
    sizes.sort_by(f64::total_cmp);
    let limit = sizes[(sizes.len() as f64 * 0.99) as usize];
    let top = values
        .iter()
        .fold(slidemap::core::spectrum::LAMBDA_ZERO, |m, &v| m.max(v));
    let bar = texts(&out.join("lyapunov.svg"))
        .into_iter()
        .find(|s| s.starts_with("λ₁ (1/s), −"))
        .expect("the λ₁ scale says its range");
    let ends: Vec<f64> = bar["λ₁ (1/s), −".len()..]
        .split(';')
        .next()
        .unwrap()
        .split(" to +")
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((ends[0] - limit).abs() <= 0.005 * limit, "{bar} vs {limit}");
    assert!((ends[1] - top).abs() <= 0.005 * top, "{bar} vs {top}");
    // Its ticks read 0 at the zero it marks.
    let ticks: Vec<f64> = texts(&out.join("lyapunov.svg"))
        .iter()
        .filter_map(|s| s.replace('−', "-").parse::<f64>().ok())
        .collect();
    assert!(ticks.contains(&0.0), "{ticks:?}");
    assert!(ticks.iter().any(|v| *v < 0.0), "{ticks:?}");
}

/// A small basin map at fs = 2.55, f0 = 2, its figures as SVG, into `out`.
fn basin_map(out: &Path) {
    let args = "sweep --x x2_0=-5:15:12 --y x3_0=-5:15:8 --set fs=2.55 --set f0=2 --transient 40 --window 20 --format csv --backend cpu --json";
    svg_run(&args.split(' ').collect::<Vec<_>>(), out);
}

#[test]
fn a_basin_maps_legend_says_what_each_attractor_is() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("basin");
    basin_map(&out);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let named: Vec<String> = run["summary"]["attractor_names"]
        .as_array()
        .expect("run.json names the attractors")
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    // The legend holds each name, on one line or (too wide for the key)
    // wrapped between its words, its share on a line of its own.
    let all = texts(&out.join("attractor.svg")).join("\n");
    for name in &named {
        let at = name.rfind(" (").unwrap();
        let (words, share) = (&name[..at], &name[at + 1..]);
        let wrapped = all.contains(&format!("\n{share}"))
            && all.replace('\n', " ").contains(&format!("{words} {share}"));
        assert!(
            all.contains(name.as_str()) || wrapped,
            "{name} not in {all}"
        );
    }
    // Each names its label, regime and period, and its share of the table.
    let (labels, total) = counts(&out.join("map.csv"), "attractor");
    for (label, n) in &labels {
        let entry = named
            .iter()
            .find(|s| s.starts_with(&format!("{label}: ")))
            .unwrap_or_else(|| panic!("attractor {label} unnamed in {named:?}"));
        assert!(
            entry.ends_with(&format!("({})", share(*n, total))),
            "{entry}"
        );
        if label.parse::<u32>().is_ok() {
            assert!(
                entry.contains("period")
                    && ["stick", "slip", "no-contact"]
                        .iter()
                        .any(|r| entry.contains(r)),
                "{entry}"
            );
        }
    }
}

#[test]
fn trace_and_bifurcation_figures_as_svg_are_text() {
    let dir = tempfile::tempdir().unwrap();
    svg_run(
        &[
            "trace",
            "--set",
            "fs=2.55",
            "--set",
            "f0=2",
            "--lyapunov",
            "--transient",
            "40",
            "--window",
            "20",
        ],
        &dir.path().join("trace"),
    );
    let trace = texts(&dir.path().join("trace/trace.svg"));
    assert!(trace.iter().any(|s| s == "K₁ = n·F₁"), "{trace:?}");
    let phase = texts(&dir.path().join("trace/phase.svg"));
    assert!(
        phase.iter().any(
            |s| s.starts_with("phase portrait and stroboscopic section: ") && s.contains("λ₁ = ")
        ),
        "{phase:?}"
    );
    assert!(phase.iter().any(|s| s == "Σ"));
    sigma_name_clears_its_line(&dir.path().join("trace/phase.svg"));
    svg_run(
        &[
            "bifurcation",
            "--param",
            "fs=0:3:31",
            "--lyapunov",
            "--transient",
            "20",
            "--window",
            "10",
            "--backend",
            "cpu",
        ],
        &dir.path().join("bif"),
    );
    let bif = texts(&dir.path().join("bif/bifurcation.svg"));
    // One shared x label.
    assert_eq!(
        bif.iter().filter(|s| *s == "fₛ (1/s²)").count(),
        1,
        "{bif:?}"
    );
    for t in trace.iter().chain(&phase).chain(&bif) {
        assert!(!minus_zero(t), "{t}");
    }
}

/// The phase portrait's "Σ" sits wholly above its line (the line through
/// its panel nearest to it), not struck through by it: the glyph's
/// baseline (its anchor y plus its shift dy, in em or ex of its size) is
/// above the line, and Σ has no descender.
fn sigma_name_clears_its_line(path: &Path) {
    let svg = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let number = |n: roxmltree::Node, k: &str| n.attribute(k).unwrap().parse::<f64>().unwrap();
    let sigma = doc
        .descendants()
        .find(|n| n.tag_name().name() == "text" && n.text().map(str::trim) == Some("Σ"))
        .expect("a Σ");
    let (x, y, size) = (
        number(sigma, "x"),
        number(sigma, "y"),
        number(sigma, "font-size"),
    );
    let dy = sigma.attribute("dy").unwrap_or("0");
    let shift = if let Some(em) = dy.strip_suffix("em") {
        em.parse::<f64>().unwrap() * size
    } else if let Some(ex) = dy.strip_suffix("ex") {
        ex.parse::<f64>().unwrap() * size * 0.5
    } else {
        dy.parse::<f64>().unwrap()
    };
    // Horizontal two-point lines across the text's x: (y, length).
    let lines: Vec<(f64, f64)> = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "polyline")
        .filter_map(|n| {
            let p: Vec<f64> = n
                .attribute("points")?
                .split([' ', ','])
                .filter(|v| !v.is_empty())
                .map(|v| v.parse().unwrap())
                .collect();
            (p.len() == 4 && p[1] == p[3] && p[0].min(p[2]) <= x && x <= p[0].max(p[2]))
                .then(|| (p[1], (p[2] - p[0]).abs()))
        })
        .filter(|&(_, length)| length > 10.0 * size)
        .collect();
    let line = lines
        .iter()
        .map(|l| l.0)
        .min_by(|a, b| (a - y).abs().total_cmp(&(b - y).abs()))
        .expect("the Σ line");
    assert!(
        y + shift < line,
        "Σ's baseline at {} is not above its line at {line}",
        y + shift
    );
}

#[test]
fn a_map_drawn_in_both_formats_merges_again() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let run = |args: &[&str]| {
        let o = common::slidemap().args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let o = out.to_str().unwrap();
    run(&[
        "sweep",
        "--x",
        "fs=1:2:8",
        "--y",
        "f0=2:3:6",
        "--tile",
        "4",
        "--transient",
        "6",
        "--window",
        "3",
        "--backend",
        "cpu",
        "--out",
        o,
    ]);
    run(&["merge", o, "--figure-format", "svg"]);
    run(&["merge", o]);
    for name in ["regime.png", "regime.svg", "duty.png", "duty.svg"] {
        assert!(out.join(name).is_file(), "{name}");
    }
}

/// A colour bar stands clear of its map: nothing is written between the
/// map and the bar, its ticks stand to its right with a gap for their
/// marks, its title to the right of its ticks, and no text leaves the
/// figure.
#[test]
fn a_colour_bars_ticks_and_title_stand_to_its_right() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    svg_run(
        &[
            "sweep",
            "--x",
            "fs=0:3:12",
            "--y",
            "f0=2:5:8",
            "--transient",
            "6",
            "--window",
            "3",
        ],
        &out,
    );
    let svg = std::fs::read_to_string(out.join("duty.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let number = |n: roxmltree::Node, a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
    // In pixels: the viewBox (the width itself is in inches).
    let width: f64 = doc
        .root_element()
        .attribute("viewBox")
        .unwrap()
        .split(' ')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    // The map's raster, then the bar's: the two images, left to right.
    let mut images: Vec<(f64, f64)> = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "image")
        .map(|n| (number(n, "x"), number(n, "x") + number(n, "width")))
        .collect();
    images.sort_by(|a, b| a.0.total_cmp(&b.0));
    let [map, bar] = images[..] else {
        panic!("duty.svg has {} images, not a map and a bar", images.len());
    };
    let texts: Vec<(f64, String)> = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "text")
        .map(|n| {
            (
                number(n, "x"),
                n.text().unwrap_or_default().trim().to_string(),
            )
        })
        .collect();
    for (x, t) in &texts {
        assert!(
            !(*x > map.1 && *x < bar.0),
            "'{t}' at x = {x} stands between the map (to {}) and its bar (from {})",
            map.1,
            bar.0
        );
        assert!(
            *x < width,
            "'{t}' at x = {x} is outside the figure ({width} wide)"
        );
    }
    let ticks: Vec<f64> = texts
        .iter()
        .filter(|(x, t)| *x > bar.1 && t.replace('−', "-").parse::<f64>().is_ok())
        .map(|(x, _)| *x)
        .collect();
    assert!(ticks.len() >= 3, "the bar's ticks: {texts:?}");
    let gap = ticks.iter().fold(f64::INFINITY, |m, &x| m.min(x - bar.1));
    assert!(gap >= 8.0, "a tick label {gap} px from the bar");
    let title = texts
        .iter()
        .find(|(_, t)| t == "duty")
        .expect("the bar's title");
    assert!(
        ticks.iter().all(|&x| x < title.0),
        "the title at {} before a tick",
        title.0
    );
}

/// A 6 × 4 map over a short horizon, its figures as SVG, with `extra`
/// flags; its folder (which lives as long as the first value).
fn tiny_svg_map(extra: &[&str]) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let mut args = vec!["sweep", "--x", "fs=0:3:6", "--y", "f0=2:5:4"];
    args.extend(["--transient", "6", "--window", "3"]);
    args.extend(extra);
    svg_run(&args, &out);
    (dir, out)
}

/// No legend entry nests parentheses: a class's name and its share read
/// "periodic, k ≤ 16 (100 %)", not "periodic (k ≤ 16) (100 %)".
#[test]
fn legend_entries_hold_one_parenthesis() {
    let (_dir, out) = tiny_svg_map(&["--lyapunov"]);
    for svg in svgs(&out) {
        for t in texts(&svg) {
            assert!(!t.contains(") ("), "{}: '{t}'", svg.display());
        }
    }
}

/// An SVG is sized in print units: its width in inches at 300 dpi (3.5 in,
/// a journal column, by default), its viewBox in pixels.
#[test]
fn svgs_are_sized_in_inches() {
    let (_dir, out) = tiny_svg_map(&[]);
    let figures = svgs(&out);
    assert!(!figures.is_empty());
    for svg in figures {
        let text = std::fs::read_to_string(&svg).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap();
        let root = doc.root_element();
        let (width, height) = (
            root.attribute("width").unwrap(),
            root.attribute("height").unwrap(),
        );
        let view: Vec<f64> = root
            .attribute("viewBox")
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(width, "3.5in", "{}", svg.display());
        let inches: f64 = height
            .strip_suffix("in")
            .expect("a height in inches")
            .parse()
            .unwrap();
        assert!(
            (inches * 300.0 - view[3]).abs() < 0.5,
            "{height} for {} px",
            view[3]
        );
        assert_eq!(view[2], 1050.0);
    }
}

/// The phase portrait names its free flight and its stick in a legend, and
/// its section labels x₁(nT) without a unit (x₁ has none).
#[test]
fn the_phase_portrait_has_its_legend_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trace");
    svg_run(
        &[
            "trace",
            "--t-end",
            "12.566370614359172",
            "--transient",
            "6.283185307179586",
        ],
        &out,
    );
    let texts = texts(&out.join("phase.svg"));
    for want in ["stick", "free flight", "x₁(nT)", "x₂(nT) (rad/s)"] {
        assert!(texts.iter().any(|t| t == want), "no '{want}' in {texts:?}");
    }
    assert!(
        !texts
            .iter()
            .any(|t| t.starts_with("x₁") && t.contains("rad")),
        "{texts:?}"
    );
}

/// The cells' picture of an SVG heat map: its first image's x, y, width
/// and height.
fn plot_area(path: &Path) -> [f64; 4] {
    let svg = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let image = doc
        .descendants()
        .find(|n| n.tag_name().name() == "image")
        .unwrap_or_else(|| panic!("{} has no image", path.display()));
    ["x", "y", "width", "height"].map(|a| image.attribute(a).unwrap().parse().unwrap())
}

/// Every heat map of one basin map, whatever its legend (the attractors'
/// long names, a colour bar), has its cells in the same place and size:
/// the figures of a map line up side by side in a paper.
#[test]
fn the_heat_maps_of_one_map_share_their_plot_area() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("basin");
    basin_map(&out);
    let figures = svgs(&out);
    let names: Vec<String> = figures
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.contains(&"attractor.svg".into()) && names.contains(&"duty.svg".into()),
        "{names:?}"
    );
    let first = plot_area(&figures[0]);
    for path in &figures {
        assert_eq!(
            plot_area(path),
            first,
            "{} against {}",
            path.display(),
            names[0]
        );
    }
}

/// boundary.png tells the boundary kinds apart, each by its mark named in
/// the key (free phase closes: triangles, one for each of its points and
/// one in the key, each drawn black over white), and names the fixed
/// parameters in its subtitle.
#[test]
fn a_boundary_map_marks_each_kind_and_names_its_fixed_parameters() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("boundary");
    let args =
        "boundary --x fs=0:3:24 --y f0=2:5:20 --transient 20 --window 10 --tol 1e-3 --backend cpu";
    svg_run(&args.split(' ').collect::<Vec<_>>(), &out);
    let (kinds, _) = counts(&out.join("boundary.csv"), "kind");
    assert!(kinds.len() >= 3, "{kinds:?}");
    let all = texts(&out.join("boundary.svg"));
    for kind in kinds.keys() {
        let name = kind.replace('_', " ");
        assert!(all.contains(&name), "{name} not in {all:?}");
    }
    assert!(
        all.iter()
            .any(|t| t.starts_with("f₁ = 1.5, ω = 10; cubic backlash")),
        "{all:?}"
    );
    let svg = std::fs::read_to_string(out.join("boundary.svg")).unwrap();
    let triangles = svg.matches("<polygon").count();
    let free = kinds.get("free_phase_closes").copied().unwrap_or(0);
    assert!(free > 0, "{kinds:?}");
    assert_eq!(
        triangles,
        2 * (free + 1),
        "{free} points of free phase closes"
    );
}
