//! The manual: every relative link and image in the README, the changelog
//! and the book (`docs/`) resolves, the book's `SUMMARY.md` lists every
//! page, the README stays a front page, the data page's recipes run as
//! written with pandas, pyarrow, polars and DuckDB, and the Lyapunov
//! page's numbers are those of today's maps.

use crate::common;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every Markdown file of the manual.
fn pages() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md"), root().join("CHANGELOG.md")];
    out.extend(common::files_under(&root().join("docs"), "md"));
    out
}

/// The targets of a page's Markdown links and images: `[..](target)`.
fn targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(j) = rest.find(')') {
            out.push(rest[..j].to_string());
            rest = &rest[j..];
        }
    }
    out
}

#[test]
fn every_relative_link_and_image_resolves() {
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for t in targets(&text) {
            if t.contains("://") || t.starts_with("mailto:") || t.starts_with('#') {
                continue;
            }
            let file = t.split('#').next().unwrap();
            let target = page.parent().unwrap().join(file);
            assert!(
                target.exists(),
                "{}: the link {t} goes nowhere",
                page.strip_prefix(root()).unwrap().display()
            );
            checked += 1;
        }
    }
    assert!(checked > 40, "only {checked} links found");
}

#[test]
fn the_book_lists_every_page_and_the_readme_is_a_front_page() {
    let docs = root().join("docs");
    let summary = std::fs::read_to_string(docs.join("SUMMARY.md")).unwrap();
    let listed: Vec<PathBuf> = targets(&summary).iter().map(|t| docs.join(t)).collect();
    for page in pages().iter().filter(|p| p.starts_with(&docs)) {
        if page.ends_with("SUMMARY.md") {
            continue;
        }
        assert!(
            listed.contains(page),
            "SUMMARY.md does not list {}",
            page.display()
        );
    }
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(lines <= 250, "README.md has {lines} lines");
}

/// The Python to run the recipes with (see [`common::python`]).
fn python() -> Option<PathBuf> {
    common::python("pandas, pyarrow, polars, duckdb", "the data page's recipes")
}

/// The fenced Python blocks of a page.
fn python_blocks(text: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        match (&mut current, line.trim_start()) {
            (None, "```python") => current = Some(String::new()),
            (Some(_), "```") => blocks.push(current.take().unwrap()),
            (Some(b), _) => {
                b.push_str(line);
                b.push('\n');
            }
            _ => {}
        }
    }
    blocks
}

#[test]
fn the_data_recipes_run_as_written() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let o = common::slidemap()
        .args(["sweep", "--x", "fs=1:2:6", "--y", "f0=2:3:5", "--tile", "3"])
        .args([
            "--transient",
            "6",
            "--window",
            "3",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(dir.path().join("out/sweep"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(root().join("docs/guide/data.md")).unwrap();
    let blocks = python_blocks(&page);
    assert!(blocks.len() >= 4, "{} recipes", blocks.len());
    for block in blocks {
        let o = std::process::Command::new(&python)
            .args(["-c", &block])
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "this recipe failed:\n{block}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// One cell of a λ₁ map's table, as the book's numbers read it.
struct Cell {
    fs: f64,
    f0: f64,
    period: u32,
    regime: String,
    lambda: [f64; 2],
    dynamics: String,
}

/// The default λ₁ map (`sweep --lyapunov`, the CPU backend) in `precision`.
fn default_lyapunov_map(precision: &str, out: &std::path::Path) -> Vec<Cell> {
    common::slidemap()
        .args(["sweep", "--lyapunov", "--backend", "cpu", "--format", "csv"])
        .args(["--precision", precision, "--out"])
        .arg(out)
        .assert()
        .success();
    let mut r = csv::Reader::from_path(out.join("map.csv")).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let at = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (fs, f0, period, regime) = (at("fs"), at("f0"), at("period"), at("regime"));
    let (l1, l2, dynamics) = (at("lyap1"), at("lyap2"), at("dynamics"));
    r.records()
        .map(|row| {
            let row = row.unwrap();
            let real = |k: usize| row[k].parse::<f64>().unwrap_or(f64::NAN);
            Cell {
                fs: real(fs),
                f0: real(f0),
                period: row[period].parse().unwrap(),
                regime: row[regime].to_string(),
                lambda: [real(l1), real(l2)],
                dynamics: row[dynamics].to_string(),
            }
        })
        .collect()
}

/// `v` to two significant digits, with a true minus sign (`−0.0065`).
fn two_digits(v: f64) -> String {
    let digits = (1 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}").replace('-', "−")
}

/// A count with thousands separated (`8,171`).
fn counted(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The numbers the Lyapunov page quotes are today's: its paragraph on the
/// default λ₁ map is made again here from the two maps (cpu-f32 and
/// cpu-f64) and must stand in the page word for word. Where it does not,
/// the message gives the paragraph as it now reads.
#[test]
fn the_lyapunov_pages_numbers_are_those_of_todays_maps() {
    let dir = tempfile::tempdir().unwrap();
    let f32_map = default_lyapunov_map("f32", &dir.path().join("f32"));
    let f64_map = default_lyapunov_map("f64", &dir.path().join("f64"));
    let count = |m: &[Cell], d: &str| m.iter().filter(|c| c.dynamics == d).count();
    let unperiodic: Vec<&Cell> = f32_map
        .iter()
        .filter(|c| ["chaotic", "quasi_periodic", "long_period"].contains(&c.dynamics.as_str()))
        .collect();
    let fs_min = unperiodic
        .iter()
        .map(|c| c.fs)
        .fold(f64::INFINITY, f64::min);
    let f0_max = unperiodic
        .iter()
        .map(|c| c.f0)
        .fold(f64::NEG_INFINITY, f64::max);
    let corner = unperiodic
        .iter()
        .filter(|c| c.fs > 2.0 && c.f0 < 2.2)
        .count();
    let top = f32_map
        .iter()
        .map(|c| c.lambda[0])
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let periodic = |m: &[Cell]| -> Vec<(f64, u32, f64, f64)> {
        m.iter()
            .filter(|c| c.dynamics == "periodic")
            .map(|c| (c.lambda[0], c.period, c.fs, c.f0))
            .collect()
    };
    let p64 = periodic(&f64_map);
    let low64 = p64.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let high64 = p64.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let high32 = periodic(&f32_map)
        .into_iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap();
    // Permanent stick: λ1 + λ2 = −(c1 + c2) exactly.
    let rule = |m: &[Cell]| {
        m.iter()
            .filter(|c| c.regime == "stick")
            .map(|c| (c.lambda[0] + c.lambda[1] + 0.3).abs())
            .fold(0.0f64, f64::max)
    };
    let stick = f32_map.iter().filter(|c| c.regime == "stick").count();
    let paragraph = format!(
        "The λ1 map (`sweep --lyapunov`, cpu-f32) says what the instances without \
a period are. Of the {} (all at fs ≥ {:.2} and f0 ≤ {:.1}, and {} of them at \
fs > 2 and f0 < 2.2), {} have λ1 > 0.01, up to {}: chaotic stick-slip. {} have \
|λ1| ≤ 0.01 (quasi-periodic at this window) and {} have λ1 < −0.01 (an \
attracting orbit of a longer period, or a transient not yet over). In f64 the \
counts are {}, {} and {} of {}. The periodic instances have λ1 from {} up to {} \
in f64 (up to {} in f32, at a period-{} orbit at ({:.2}, {:.2})). All {} \
instances in permanent stick obey the exact rule λ1 + λ2 = −(c1 + c2), to \
{:.1e} in f32 and {:.1e} in f64.",
        unperiodic.len(),
        fs_min,
        f0_max,
        corner,
        count(&f32_map, "chaotic"),
        two_digits(top),
        count(&f32_map, "quasi_periodic"),
        count(&f32_map, "long_period"),
        count(&f64_map, "chaotic"),
        count(&f64_map, "quasi_periodic"),
        count(&f64_map, "long_period"),
        count(&f64_map, "chaotic")
            + count(&f64_map, "quasi_periodic")
            + count(&f64_map, "long_period"),
        two_digits(low64),
        two_digits(high64),
        two_digits(high32.0),
        high32.1,
        high32.2,
        high32.3,
        counted(stick),
        rule(&f32_map),
        rule(&f64_map),
    );
    let page = std::fs::read_to_string(root().join("docs/guide/lyapunov-maps.md")).unwrap();
    let flat = page.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        flat.contains(&paragraph),
        "docs/guide/lyapunov-maps.md must say, of today's maps:\n{paragraph}"
    );
}

/// A basin map at (`fs`, `f0`), `n` × `n` starts over the page's plane
/// (x₁(0) in [−2, 2], x₂(0) in [0, 20]): its attractors' names (with
/// their shares, as the legend gives them) and its share of starts in
/// permanent stick.
fn basin(fs: f64, f0: f64, n: usize, out: &std::path::Path) -> (Vec<String>, f64) {
    common::slidemap()
        .args(["sweep", "--x", &format!("x1_0=-2:2:{n}")])
        .args(["--y", &format!("x2_0=0:20:{n}")])
        .args(["--set", &format!("fs={fs}"), "--set", &format!("f0={f0}")])
        .args(["--backend", "cpu", "--format", "csv", "--out"])
        .arg(out)
        .assert()
        .success();
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let names = run["summary"]["attractor_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let mut r = csv::Reader::from_path(out.join("map.csv")).unwrap();
    let at = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "regime")
        .unwrap();
    let regimes: Vec<String> = r
        .records()
        .map(|row| row.unwrap()[at].to_string())
        .collect();
    let stick = regimes.iter().filter(|r| *r == "stick").count();
    (names, stick as f64 / regimes.len() as f64)
}

/// The numbers the basin page quotes are today's: the attractors at the
/// checkerboard's four points and outside it (48 × 48 starts each), the
/// share of permanent stick among them, and the legend of the 96 × 96
/// figure, made again from the runs and found in the page word for word.
#[test]
fn the_basin_pages_numbers_are_those_of_todays_maps() {
    let page = std::fs::read_to_string(root().join("docs/guide/basins.md")).unwrap();
    let flat = page.split_whitespace().collect::<Vec<_>>().join(" ");
    let dir = tempfile::tempdir().unwrap();
    let mut found = Vec::new();
    let mut stick: Vec<f64> = Vec::new();
    let mut last = Vec::new();
    for (k, (fs, f0)) in [(2.0, 2.077), (2.5, 2.05), (2.6, 2.1), (2.8, 2.0)]
        .iter()
        .enumerate()
    {
        let (names, share) = basin(*fs, *f0, 48, &dir.path().join(format!("c{k}")));
        found.push(names.len());
        stick.push(share);
        last = names;
    }
    // At (2.8, 2.0) the chaotic orbit's labels, by their shares.
    let mut chaotic: Vec<(f64, String)> = last
        .iter()
        .filter(|n| n.contains("stick-slip, no period found"))
        .map(|n| {
            let share = n.rsplit_once(" (").unwrap().1.trim_end_matches(')');
            (
                share.trim_end_matches(" %").parse().unwrap(),
                share.to_string(),
            )
        })
        .collect();
    chaotic.sort_by(|a, b| b.0.total_cmp(&a.0));
    let shares: Vec<String> = chaotic.into_iter().map(|c| c.1).collect();
    let labels = format!(
        "its starts fall into {} labels ({})",
        ["", "one", "two", "three", "four"][shares.len()],
        match shares.len() {
            1 => shares[0].clone(),
            n => format!("{} and {}", shares[..n - 1].join(", "), shares[n - 1]),
        }
    );
    assert!(flat.contains(&labels), "the page should say: {labels}");
    let low = stick.iter().copied().fold(f64::INFINITY, f64::min);
    let high = stick.iter().copied().fold(0.0, f64::max);
    let checkerboard = format!(
        "At (fs, f0) = (2.0, 2.077), (2.5, 2.05), (2.6, 2.1) and (2.8, 2.0), the {} starts find {}, {}, {} and {} attractors",
        counted(48 * 48),
        found[0],
        found[1],
        found[2],
        found[3]
    );
    let share = format!(
        "Permanent stick takes {:.0} % to {:.0} % of the starts",
        100.0 * low,
        100.0 * high
    );
    assert!(flat.contains(&share), "the page should say: {share}");
    assert!(
        flat.contains(&checkerboard),
        "the page should say: {checkerboard}"
    );
    for (k, (fs, f0)) in [(1.2, 3.0), (1.5, 3.0), (2.5, 3.0)].iter().enumerate() {
        let (names, _) = basin(*fs, *f0, 48, &dir.path().join(format!("o{k}")));
        assert_eq!(names.len(), 1, "({fs}, {f0}): {names:?}");
    }
    assert!(flat.contains(
        "Outside the checkerboard, at (1.2, 3), (1.5, 3) and (2.5, 3), every start finds the same attractor."
    ));
    let (names, _) = basin(2.55, 2.0, 96, &dir.path().join("figure"));
    let share = |name: &str| {
        name.rsplit_once(" (")
            .unwrap()
            .1
            .trim_end_matches(')')
            .to_string()
    };
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(
        names[0].starts_with("0: stick-slip, no period found"),
        "{names:?}"
    );
    assert!(
        names[1].starts_with("1: permanent stick, period 1"),
        "{names:?}"
    );
    let legend = format!(
        "the chaotic stick-slip orbit, no period found, in blue on {}, permanent stick of period 1 in orange on {}",
        share(&names[0]),
        share(&names[1])
    );
    assert!(flat.contains(&legend), "the page should say: {legend}");
}
