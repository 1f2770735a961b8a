//! The paper's figures and the located boundaries, through the command
//! line: 1-D diagrams against single reference traces, the paper's
//! orderings, boundaries confirmed by the reference on both sides, and a
//! complete `reproduce --quick`.

use crate::common::slidemap;
use serde_json::Value;
use slidemap::core::model::Backlash;
use slidemap::ensemble::Precision;
use slidemap::study::validate::Tolerance;
use std::collections::BTreeMap;
use std::path::Path;

fn json(args: &[&str]) -> Value {
    let out = slidemap().args(args).arg("--json").assert().success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

/// The reference integrator's duty at one point, from `slidemap trace`.
fn reference_duty(sets: &[String], dir: &Path) -> (f64, String) {
    let mut args = vec![
        "trace".to_string(),
        "--out".into(),
        dir.display().to_string(),
    ];
    for s in sets {
        args.extend(["--set".to_string(), s.clone()]);
    }
    let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    let v = json(&refs);
    (
        v["duty"].as_f64().unwrap(),
        v["regime"].as_str().unwrap().to_string(),
    )
}

/// (value -> (duty, regime)) for initial state 0 of a bifurcation CSV.
fn diagram_duty(csv: &Path) -> BTreeMap<String, (f64, String)> {
    let mut out = BTreeMap::new();
    let mut r = csv::Reader::from_path(csv).unwrap();
    for row in r.records() {
        let row = row.unwrap();
        if &row[1] == "0" && &row[2] == "duty" {
            out.insert(
                row[0].to_string(),
                (row[3].parse().unwrap(), row[6].to_string()),
            );
        }
    }
    out
}

fn bifurcation(param: &str, sets: &[&str], precision: &str, dir: &Path) -> Vec<(f64, f64, String)> {
    let mut args = vec![
        "bifurcation",
        "--param",
        param,
        "--backend",
        "cpu",
        "--precision",
        precision,
        "--out",
    ];
    let d = dir.display().to_string();
    args.push(&d);
    for s in sets {
        args.extend(["--set", s]);
    }
    slidemap().args(&args).assert().success();
    let mut v: Vec<(f64, f64, String)> = diagram_duty(&dir.join("bifurcation.csv"))
        .into_iter()
        .map(|(k, (d, r))| (k.parse().unwrap(), d, r))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// In f64, every point is held to the paper-point tolerance. (In f32 the
/// rounding grows next to the duty jump at fs = 1.72: measured 1.05e-4 at
/// fs = 1.7, above the f32 paper-point bound of 1e-4 but well inside its
/// p95 bound; `validate` reports such distributions.)
#[test]
fn bifurcation_csv_agrees_with_single_traces() {
    let dir = tempfile::tempdir().unwrap();
    let points = bifurcation("fs=1.4:1.8:5", &[], "f64", dir.path());
    assert_eq!(points.len(), 5);
    let tol = Tolerance::for_precision(Precision::F64, Backlash::Cubic).paper_point_duty;
    for (fs, duty, regime) in points {
        let (ref_duty, ref_regime) = reference_duty(&[format!("fs={fs}")], &dir.path().join("t"));
        assert_eq!(regime, ref_regime, "regime at fs = {fs}");
        assert!(
            (duty - ref_duty).abs() <= tol,
            "fs = {fs}: diagram duty {duty} vs trace {ref_duty}"
        );
    }
    assert!(dir.path().join("bifurcation.png").is_file());
}

#[test]
fn paper_orderings_along_fs() {
    let dir = tempfile::tempdir().unwrap();
    let points = bifurcation("fs=1.2:2.5:27", &[], "f32", dir.path());
    let at = |v: f64| points.iter().find(|p| (p.0 - v).abs() < 1e-9).unwrap();
    assert_eq!(at(1.2).1, 0.0, "stick at fs = 1.2");
    assert_eq!(at(2.5).2, "stick", "no permanent stick at fs = 2.5");
    let sticking: Vec<_> = points.iter().filter(|p| p.1 > 0.0).collect();
    for w in sticking.windows(2) {
        assert!(
            w[1].1 >= w[0].1,
            "duty falls from fs = {} to {}",
            w[0].0,
            w[1].0
        );
    }
}

#[test]
fn paper_orderings_along_f0() {
    let dir = tempfile::tempdir().unwrap();
    let points = bifurcation("f0=3:4.6:17", &["fs=1.5"], "f32", dir.path());
    let duty = |v: f64| points.iter().find(|p| (p.0 - v).abs() < 1e-9).unwrap().1;
    // Shrinks, then grows, then vanishes before 4.6.
    assert!(duty(3.5) < duty(3.0), "{} !< {}", duty(3.5), duty(3.0));
    assert!(duty(4.0) > duty(3.5), "{} !> {}", duty(4.0), duty(3.5));
    assert!(duty(4.5) > 0.0);
    assert_eq!(duty(4.6), 0.0);
}

/// `boundary` along one parameter; the reference, run independently through
/// `trace`, must see stick on one side of the reported bracket and none on
/// the other.
fn confirmed_boundary(param: &str, sets: &[&str], from: &str, to: &str) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().display().to_string();
    let mut args = vec![
        "boundary",
        "--param",
        param,
        "--backend",
        "cpu",
        "--out",
        &d,
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let v = json(&args);
    let bs = v["boundaries"].as_array().unwrap();
    assert_eq!(bs.len(), 1, "{v}");
    let b = &bs[0];
    assert_eq!(b["regime_lo"], from);
    assert_eq!(b["regime_hi"], to);
    assert_eq!(b["kind"], "grazing_sliding");
    let (lo, hi) = (b["lo"].as_f64().unwrap(), b["hi"].as_f64().unwrap());
    assert!(hi - lo <= 1e-6 && lo < hi, "bracket [{lo}, {hi}]");
    let name = param.split('=').next().unwrap();
    let side = |value: f64| {
        let mut s: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        s.push(format!("{name}={value}"));
        reference_duty(&s, &dir.path().join("t")).0
    };
    let (d_lo, d_hi) = (side(lo), side(hi));
    assert!(
        (d_lo > 0.0) != (d_hi > 0.0),
        "duty {d_lo} at {lo} and {d_hi} at {hi}"
    );
    b["value"].as_f64().unwrap()
}

#[test]
fn boundary_finds_where_stick_vanishes_along_f0() {
    let v = confirmed_boundary("f0=4.4:4.7", &["fs=1.5"], "stick_slip", "no_contact");
    assert!((4.4..4.7).contains(&v));
}

#[test]
fn boundary_finds_where_stick_appears_along_fs() {
    let v = confirmed_boundary("fs=1.2:1.5", &[], "slip", "stick_slip");
    assert!((1.2..1.5).contains(&v));
}

#[test]
fn reproduce_quick_writes_every_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = slidemap()
        .args([
            "reproduce",
            "--quick",
            "--backend",
            "cpu",
            "--json",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    // Every claim of the paper holds on the recomputed figures.
    let report: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let verdicts = report["verdicts"].as_array().unwrap();
    assert_eq!(verdicts.len(), 4, "{verdicts:?}");
    for v in verdicts {
        assert_eq!(v["agrees"], true, "{} differs from the paper", v["figure"]);
    }
    let vanish = report["vanish"]["value"].as_f64().unwrap();
    assert!(
        (vanish - 4.532).abs() < 0.01,
        "stick vanishes at f0 = {vanish}"
    );
    let index = std::fs::read_to_string(dir.path().join("index.md")).unwrap();
    let figures: Vec<&str> = index
        .lines()
        .filter_map(|l| {
            l.strip_prefix("![")
                .and_then(|r| r.split("](").nth(1))
                .and_then(|r| r.strip_suffix(')'))
        })
        .collect();
    for fig in [
        "fig6_7_fs.png",
        "fig8_fs_1.2.png",
        "fig9_10_f0.png",
        "fig11_f0_4.png",
        "fig12_f0_4.531.png",
        "map/regime.png",
        "map/lyapunov.png",
        "map/dynamics.png",
    ] {
        assert!(figures.contains(&fig), "{fig} not in index.md");
    }
    // Two diagrams, 5 + 3 + 3 time histories and four maps.
    assert_eq!(figures.len(), 17, "{figures:?}");
    assert!(
        index.contains("## The largest Lyapunov exponent"),
        "{index}"
    );
    for fig in figures {
        let bytes = std::fs::read(dir.path().join(fig)).unwrap_or_else(|e| panic!("{fig}: {e}"));
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{fig} is not a PNG"
        );
        // A blank figure of this size compresses to a few kilobytes.
        assert!(
            bytes.len() > 20_000,
            "{fig} looks blank ({} bytes)",
            bytes.len()
        );
    }
    assert!(index.matches("**agrees**").count() + index.matches("**differs**").count() >= 4);
}

#[test]
fn boundary_on_a_map_agrees_with_the_one_dimensional_search() {
    // The 2-D search refines the column fs = 1.5 of a small map; the 1-D
    // search along f0 at fs = 1.5 (a different path through the code) and
    // the reference on both sides of its bracket must agree with it.
    let one_d = confirmed_boundary("f0=4.4:4.7", &["fs=1.5"], "stick_slip", "no_contact");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().display().to_string();
    slidemap()
        .args([
            "boundary",
            "--x",
            "fs=1.4:1.6:3",
            "--y",
            "f0=4.4:4.7:4",
            "--tol",
            "1e-6",
            "--backend",
            "cpu",
            "--out",
            &d,
        ])
        .assert()
        .success();
    let mut rows = csv::Reader::from_path(dir.path().join("boundary.csv")).unwrap();
    let headers = rows.headers().unwrap().clone();
    assert_eq!(&headers[0], "fs");
    assert_eq!(&headers[1], "f0");
    let column: Vec<csv::StringRecord> = rows
        .records()
        .map(|r| r.unwrap())
        .filter(|r| r[0].parse::<f64>().unwrap() == 1.5 && &r[2] == "f0")
        .collect();
    assert_eq!(column.len(), 1, "{column:?}");
    let two_d: f64 = column[0][1].parse().unwrap();
    assert!((two_d - one_d).abs() <= 2e-6, "2-D {two_d}, 1-D {one_d}");
    let png = std::fs::read(dir.path().join("boundary.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
}
