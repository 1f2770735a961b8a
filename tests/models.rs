//! The model files on the reference integrator: exact solutions of the
//! shipped models' sliding segments, Den Hartog's closed form for the
//! Coulomb oscillator, and the tangent basis through crossings and
//! sliding against finite differences of the flow.

use slidemap::core::system::{Side, System};
use slidemap::reference::system::{SystemRecord, SystemRun};

/// `slidemap` with the words of `line` and `--out out`, which succeeds;
/// its stdout.
fn ran(line: &str, out: &std::path::Path) -> Vec<u8> {
    let assert = crate::common::slidemap()
        .args(line.split_whitespace())
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    assert.get_output().stdout.clone()
}

fn run(sys: &System, x0: &[f64], t_end: f64, lyapunov: bool) -> SystemRecord {
    let mut r = SystemRun::new(sys, sys.defaults(), 0.0, t_end).unwrap();
    r.x0 = x0.to_vec();
    r.lyapunov = lyapunov;
    r.solver.rtol = 1e-12;
    r.solver.atol = 1e-14;
    r.integrate().unwrap()
}

/// The first root of `f` in [a, b], by bisection, given a sign change.
fn root(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    assert!(fa * f(b) < 0.0);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if f(m) * fa > 0.0 {
            a = m
        } else {
            b = m
        }
    }
    0.5 * (a + b)
}

/// The relay system slides from its start: on x1 = 0 the sliding field is
/// x2' = x3 + 2σ x2, x3' = −x2, whose solution for σ = 1 is
/// e^t (I + t (A − I)) x0; the slide ends where x2 reaches −1 (K₋ = 0).
#[test]
fn the_relay_system_slides_as_its_exact_solution() {
    let sys = System::shipped("relay_feedback").unwrap();
    let rec = run(&sys, &sys.start.clone(), 4.0, false);
    let (x2, x3) = (-0.001f64, -0.02f64);
    let s = x2 + x3;
    let exact = |t: f64| [0.0, t.exp() * (x2 + t * s), t.exp() * (x3 - t * s)];
    let t_exit = root(|t| exact(t)[1] + 1.0, 0.0, 4.0);
    let first = &rec.switches[0];
    assert_eq!((first.from, first.to), (Side::Sliding, Side::Minus));
    assert!((first.t - t_exit).abs() < 1e-9, "{} vs {t_exit}", first.t);
    for (got, want) in first.x.iter().zip(exact(t_exit)) {
        assert!(
            (got - want).abs() < 1e-8,
            "{:?} vs {:?}",
            first.x,
            exact(t_exit)
        );
    }
}

/// The Stribeck oscillator sticks to the belt from x = (0, v_s): x1 = v_s t
/// until K₋ = −c v_s − k x1 + A(α + λ) + ε cos ωt falls to zero.
#[test]
fn the_stribeck_oscillator_sticks_until_its_static_friction_is_spent() {
    let sys = System::shipped("stribeck_belt").unwrap();
    let p = |name: &str| sys.defaults()[sys.param_index(name).unwrap()];
    let rec = run(&sys, &[0.0, p("v_s")], 8.0, false);
    let k_minus = |t: f64| {
        -p("c") * p("v_s") - p("k") * p("v_s") * t
            + p("A") * (p("alpha") + p("lambda"))
            + p("epsilon") * (p("omega") * t).cos()
    };
    let t_exit = root(k_minus, 0.0, 8.0);
    let first = &rec.switches[0];
    assert_eq!((first.from, first.to), (Side::Sliding, Side::Minus));
    assert!((first.t - t_exit).abs() < 1e-9, "{} vs {t_exit}", first.t);
    assert!((first.x[0] - p("v_s") * t_exit).abs() < 1e-9);
    assert!(rec.shares[Side::Sliding as usize] > 0.3);
}

/// Den Hartog's steady motion without stops of ẍ + x = a cos ωt − F sign ẋ
/// (ζ = 0, v_b = 0): a symmetric oscillation at the forcing period, of
/// amplitude X = a sqrt(V² − (F/a)² U²) with V = 1/(1 − ω²) and
/// U = sin(π/ω) / (ω (1 + cos(π/ω))).
#[test]
fn the_coulomb_oscillator_keeps_den_hartogs_amplitude() {
    let sys = System::shipped("coulomb_oscillator").unwrap();
    let defaults = sys.defaults();
    let (a, omega, f) = (defaults[1], defaults[2], defaults[3]);
    let v = 1.0 / (1.0 - omega * omega);
    let u = (std::f64::consts::PI / omega).sin()
        / (omega * (1.0 + (std::f64::consts::PI / omega).cos()));
    let amplitude = a * (v * v - (f / a).powi(2) * u * u).sqrt();
    let period = std::f64::consts::TAU / omega;
    let mut r = SystemRun::new(&sys, defaults.clone(), 380.0 * period, 400.0 * period).unwrap();
    r.solver.rtol = 1e-12;
    r.solver.atol = 1e-14;
    let rec = r.integrate().unwrap();
    // The velocity's zeros are the switches: there x1 = ±X, twice a period.
    let turns: Vec<_> = rec.switches.iter().filter(|s| s.t >= r.t_window).collect();
    assert_eq!(turns.len(), 40, "two turns a period, no stops");
    for s in &turns {
        assert!(s.to != Side::Sliding);
        assert!(
            (s.x[0].abs() - amplitude).abs() < 1e-8,
            "{} vs {amplitude}",
            s.x[0]
        );
    }
    for pair in turns.windows(2) {
        assert!((pair[1].t - pair[0].t - period / 2.0).abs() < 1e-8);
    }
    assert_eq!(rec.shares[Side::Sliding as usize], 0.0);
    // The stroboscopic points repeat: the motion has the forcing's period.
    let s = &rec.sections;
    let (last, before) = (&s[s.len() - 1], &s[s.len() - 2]);
    for (a, b) in last.x.iter().zip(&before.x) {
        assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", last.x, before.x);
    }
}

/// The tangent basis carried through the derived Jacobians and saltation
/// matrices equals the flow map's Jacobian by central differences, over
/// runs that cross Σ, enter sliding and leave it.
fn tangent_matches_differences(name: &str, x0: &[f64], t_end: f64, want: &[(Side, Side)]) {
    let sys = System::shipped(name).unwrap();
    let n = sys.dimension();
    let rec = run(&sys, x0, t_end, true);
    let seen: Vec<(Side, Side)> = rec.switches.iter().map(|s| (s.from, s.to)).collect();
    let times: Vec<f64> = rec.switches.iter().map(|s| s.t).collect();
    assert_eq!(seen, want, "{name}: the run's switches at {times:?}");
    let tangent = rec.tangent.unwrap();
    // Central differences err by about eps² in truncation and by the
    // solver's error (1e-12 relative, more where a field has a kink at Σ
    // such as the Stribeck law's |v_r|) over eps in noise: 1e-5 balances
    // the two.
    let eps = 1e-5;
    for j in 0..n {
        let shifted = |d: f64| {
            let mut x = x0.to_vec();
            x[j] += d;
            run(&sys, &x, t_end, false).end.x
        };
        let (up, down) = (shifted(eps), shifted(-eps));
        for i in 0..n {
            let fd = (up[i] - down[i]) / (2.0 * eps);
            let got = tangent[j * n + i];
            assert!(
                (got - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                "{name}: ∂x{i}/∂x{j}(0) = {got} by the tangent, {fd} by differences"
            );
        }
    }
}

#[test]
fn saltation_through_a_crossing_matches_differences() {
    use Side::*;
    tangent_matches_differences("coulomb_oscillator", &[1.5, 0.2], 1.0, &[(Plus, Minus)]);
    tangent_matches_differences("stribeck_belt", &[5.0, 1.3], 0.5, &[(Plus, Minus)]);
    tangent_matches_differences(
        "relative_rotation",
        &[0.3, 10.0, 9.7],
        0.5,
        &[(Minus, Plus)],
    );
}

#[test]
fn saltation_through_sliding_matches_differences() {
    use Side::*;
    tangent_matches_differences("coulomb_oscillator", &[1.0, 0.05], 0.8, &[(Plus, Sliding)]);
    tangent_matches_differences(
        "relay_feedback",
        &[-0.01, 0.5, 0.0],
        0.5,
        &[(Minus, Sliding), (Sliding, Plus)],
    );
}

/// The CPU ensemble, and the wgpu backend where there is an adapter
/// (lavapipe in CI), against the reference, instance by instance: the
/// share of the window on each side.
fn ensemble_matches_reference(
    name: &str,
    vary: &str,
    values: &[f64],
    steps: u64,
    transient: f64,
    window: f64,
    tol: f64,
) {
    use slidemap::ensemble::model::ModelJob;
    use slidemap::Precision;
    let sys = System::shipped(name).unwrap();
    let k = sys.param_index(vary).unwrap();
    let params: Vec<Vec<f64>> = values
        .iter()
        .map(|&v| {
            let mut p = sys.defaults();
            p[k] = v;
            p
        })
        .collect();
    let mut s = Vec::new();
    let periods: Vec<Option<f64>> = params.iter().map(|p| sys.period(p, &mut s)).collect();
    let (dt, transient_steps, window_steps, strobe): (Vec<f64>, u64, u64, u64) = match periods[0] {
        Some(_) => (
            periods.iter().map(|t| t.unwrap() / steps as f64).collect(),
            (transient * steps as f64) as u64,
            (window * steps as f64) as u64,
            steps,
        ),
        None => (
            vec![1.0 / steps as f64; params.len()],
            (transient * steps as f64) as u64,
            (window * steps as f64) as u64,
            0,
        ),
    };
    let gpu = crate::common::gpu();
    let backends: Vec<(&str, Precision)> = [("cpu", Precision::F64), ("cpu", Precision::F32)]
        .into_iter()
        .chain(gpu.iter().flat_map(|g| {
            let f64 = g.supports_f64.then_some(("wgpu", Precision::F64));
            std::iter::once(("wgpu", Precision::F32)).chain(f64)
        }))
        .collect();
    for (backend, precision) in backends {
        let job = ModelJob {
            system: &sys,
            params: params.clone(),
            x0: vec![sys.start.clone()],
            steps: dt.clone(),
            transient_steps,
            window_steps,
            strobe_every: strobe,
            event_cap: 8,
            period_max: 16,
            lyapunov: false,
            precision,
        };
        let got = match backend {
            "cpu" => job.run(&slidemap::Silent).unwrap(),
            _ => gpu
                .as_ref()
                .unwrap()
                .run_model(&job, &slidemap::Silent)
                .unwrap(),
        };
        for (i, p) in params.iter().enumerate() {
            let span = |t: f64| periods[i].map_or(t, |period| t * period);
            let r =
                SystemRun::new(&sys, p.clone(), span(transient), span(transient + window)).unwrap();
            let rec = r.integrate().unwrap();
            let far = got[i]
                .shares
                .iter()
                .zip(&rec.shares)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                far <= tol,
                "{name} {vary} = {}: {backend} {precision:?} shares {:?}, reference {:?}",
                values[i],
                got[i].shares,
                rec.shares
            );
        }
    }
}

#[test]
fn models_on_every_backend_match_the_reference() {
    ensemble_matches_reference(
        "coulomb_oscillator",
        "F",
        &[0.05, 0.2, 0.5, 0.8, 1.2],
        128,
        40.0,
        10.0,
        1e-3,
    );
    ensemble_matches_reference(
        "stribeck_belt",
        "epsilon",
        &[0.2, 1.0, 2.0, 3.0],
        128,
        40.0,
        10.0,
        1e-3,
    );
    ensemble_matches_reference(
        "relay_feedback",
        "sigma",
        &[0.5, 1.0, 1.5],
        4000,
        3.0,
        3.0,
        1e-3,
    );
    ensemble_matches_reference(
        "relative_rotation",
        "fs",
        &[1.0, 1.5, 2.5],
        64,
        40.0,
        10.0,
        1e-3,
    );
}

/// `slidemap sweep --model` writes a map named in the model's words: the
/// table's columns after its axes and states, the regimes after its
/// sides, run.json with the model's text and hash.
#[test]
fn a_model_map_is_named_after_its_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    crate::common::slidemap()
        .args([
            "sweep",
            "--model",
            "coulomb_oscillator",
            "--x",
            "F=0:1.2:6",
            "--y",
            "omega=0.4:0.8:3",
        ])
        .args([
            "--transient",
            "60",
            "--window",
            "20",
            "--precision",
            "f64",
            "--format",
            "csv",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let table = std::fs::read_to_string(out.join("map.csv")).unwrap();
    let mut lines = table.lines();
    assert_eq!(
        lines.next().unwrap(),
        "F,omega,ix,iy,share_minus,share_plus,share_sliding,switches,period,diverged,regime,x1_end,x2_end"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 18);
    // F = 0: no friction, so never stuck; F = 1.2 > a = 1: stuck throughout.
    let regime = |f: &str| rows.iter().find(|r| r[0] == f && r[3] == "1").unwrap()[10].to_string();
    assert_eq!(regime("0"), "slip backward + slip forward");
    assert_eq!(regime("1.2"), "stick");
    // Den Hartog's motion without stops (F = 0.48 at ω = 0.6) has the
    // forcing's period: its stroboscopic points repeat after one.
    let cell = rows
        .iter()
        .find(|r| r[0] == "0.48" && r[1].starts_with("0.6"))
        .unwrap();
    assert_eq!((cell[8], cell[10]), ("1", "slip backward + slip forward"));
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let model = &record["config"]["model"];
    let shipped = System::shipped("coulomb_oscillator").unwrap();
    assert_eq!(model["text"], shipped.text.as_str());
    assert_eq!(model["hash"], shipped.hash.as_str());
    assert_eq!(record["command"], "model-sweep");
    for file in ["regime.png", "sliding.png"] {
        assert!(out.join(file).is_file(), "{file}");
    }
    // The paper's reader refuses the folder, naming the one that reads
    // it; that one reads every cell back as it was written.
    let refused = slidemap::open_map(&out).unwrap_err().to_string();
    assert!(refused.contains("holds a model file's map"), "{refused}");
    let opened = slidemap::study::model_map::open(&out).unwrap();
    let written: Vec<String> = table.lines().skip(1).map(String::from).collect();
    let again = dir.path().join("again");
    std::fs::create_dir(&again).unwrap();
    opened
        .write_table(&again, slidemap::io::table::TableFormat::Csv)
        .unwrap();
    let read_back = std::fs::read_to_string(again.join("map.csv")).unwrap();
    assert_eq!(read_back.lines().skip(1).collect::<Vec<_>>(), written);
}

/// A bad model file is refused before any work, in one line that names
/// the file, the line and the column; a trace of a good one writes its
/// samples under the states' names.
#[test]
fn model_files_are_refused_by_line_and_column_and_traced_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "name = \"b\"\nswitching = \"x - q\"\n[[state]]\nname = \"x\"\n[field]\nminus = [\"1\"]\nplus = [\"-1\"]\n").unwrap();
    let assert = crate::common::slidemap()
        .arg("model")
        .arg(&bad)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).to_string();
    assert!(
        stderr.contains("bad.toml:2:18: unknown symbol 'q'"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let out = dir.path().join("trace");
    crate::common::slidemap()
        .args([
            "trace",
            "--model",
            "relay_feedback",
            "--t-end",
            "2",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,x1,x2,x3,side\n"), "{}", &trace[..40]);
    let switches = std::fs::read_to_string(out.join("switches.csv")).unwrap();
    // The relay system slides from its start until x2 reaches -1 (see the
    // exact solution above, at t ≈ 2.8), so its first row is later than 2.
    assert_eq!(switches.lines().count(), 1, "{switches}");
    assert!(out.join("trace.png").is_file());
}

/// `slidemap validate --model` runs the model's CPU ensemble in both
/// precisions against its reference and passes within its limits.
#[test]
fn a_model_validates_against_its_reference() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("validate");
    let assert = crate::common::slidemap()
        .args([
            "validate",
            "--model",
            "coulomb_oscillator",
            "--x",
            "omega=0.4:1.6:4",
            "--y",
            "F=0:1.2:3",
            "--json",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let report: serde_json::Value = serde_json::from_slice(&assert.get_output().stdout).unwrap();
    assert_eq!(report["passed"], true);
    assert_eq!(report["comparisons"].as_array().unwrap().len(), 2);
    let table = std::fs::read_to_string(out.join("instances.csv")).unwrap();
    assert_eq!(table.lines().count(), 13);
    assert!(
        table.starts_with("omega,F,reference_minus,reference_plus,reference_sliding,cpu_f32_minus")
    );
}

/// `slidemap bifurcation --model` plots each value's section points: for
/// the Coulomb oscillator, Den Hartog's motion without stops is of the
/// forcing's period (its stroboscopic points repeat), and past F = a the
/// mass is stuck with x2 = 0.
#[test]
fn a_model_bifurcation_diagram_has_its_section_points() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bif");
    ran(
        "bifurcation --model coulomb_oscillator --param F=0.2:1.2:3 --transient 400 --window 60",
        &out,
    );
    let table = std::fs::read_to_string(out.join("bifurcation.csv")).unwrap();
    let mut lines = table.lines();
    assert_eq!(lines.next().unwrap(), "F,t,x1,x2,side");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').take(4).map(|v| v.parse().unwrap()).collect())
        .collect();
    for f in [0.2, 1.2] {
        let points: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] == f).collect();
        assert!(points.len() >= 5, "F = {f}: {} points", points.len());
        for p in &points {
            assert!(
                (p[2] - points[0][2]).abs() < 1e-6 && (p[3] - points[0][3]).abs() < 1e-6,
                "F = {f}: {p:?}"
            );
        }
        if f > 1.0 {
            assert!(points[0][3].abs() < 1e-12, "stuck: x2 = {}", points[0][3]);
        }
    }
    assert!(out.join("bifurcation.png").is_file());
}

/// The reference's Lyapunov spectrum of a model, n exponents for n states:
/// without friction the Coulomb oscillator with damping ζ is linear, and
/// both exponents are −ζ (its eigenvalues are −ζ ± i√(1 − ζ²)). Over a
/// finite window each exponent of a rotating pair is off by the log of a
/// bounded ratio over the window's length, while their sum is the
/// Jacobian's trace, −2ζ, exactly (Liouville); with
/// friction above the forcing the mass sticks for ever, the sliding
/// entry removes the direction across Σ (−∞) and x1 stays where it stuck
/// (0).
#[test]
fn the_reference_spectrum_of_a_model_has_its_exact_values() {
    let sys = System::shipped("coulomb_oscillator").unwrap();
    let at = |name: &str| sys.param_index(name).unwrap();
    let mut p = sys.defaults();
    p[at("zeta")] = 0.1;
    p[at("F")] = 0.0;
    let period = std::f64::consts::TAU / p[at("omega")];
    let mut r = SystemRun::new(&sys, p.clone(), 20.0 * period, 120.0 * period).unwrap();
    r.x0 = vec![0.3, 0.0];
    r.lyapunov = true;
    let l = r.integrate().unwrap().exponents.unwrap();
    assert_eq!(l.len(), 2);
    assert!((l[0] + l[1] + 0.2).abs() < 1e-9, "{l:?}");
    let window = 100.0 * period;
    for v in &l {
        assert!((v + 0.1).abs() < 1.0 / window, "{l:?}");
    }
    p[at("zeta")] = 0.0;
    p[at("F")] = 1.2;
    let mut r = SystemRun::new(&sys, p, 5.0 * period, 25.0 * period).unwrap();
    r.x0 = vec![0.1, 0.0];
    r.lyapunov = true;
    let rec = r.integrate().unwrap();
    let l = rec.exponents.unwrap();
    assert!((rec.shares[Side::Sliding as usize] - 1.0).abs() < 1e-12);
    assert!(l[0].abs() < 1e-9 && l[1] == f64::NEG_INFINITY, "{l:?}");
}

/// The period search limit is a setting: a search up to 3 finds the same
/// periods as one up to 16 where those are at most 3, and none elsewhere.
#[test]
fn the_period_search_stops_at_its_limit() {
    use slidemap::ensemble::model::ModelJob;
    let sys = System::shipped("relay_feedback").unwrap();
    let k = sys.param_index("sigma").unwrap();
    let params: Vec<Vec<f64>> = (0..8)
        .map(|i| {
            let mut p = sys.defaults();
            p[k] = 0.5 + 0.15 * i as f64;
            p
        })
        .collect();
    let periods = |period_max: u32| -> Vec<u32> {
        let job = ModelJob {
            system: &sys,
            params: params.clone(),
            x0: vec![sys.start.clone()],
            steps: vec![1e-3; params.len()],
            transient_steps: 10_000,
            window_steps: 10_000,
            strobe_every: 0,
            event_cap: 8,
            period_max,
            lyapunov: false,
            precision: slidemap::Precision::F64,
        };
        job.run(&slidemap::Silent)
            .unwrap()
            .iter()
            .map(|o| o.period)
            .collect()
    };
    let (wide, narrow) = (periods(16), periods(3));
    assert!(wide.iter().any(|&p| p > 3), "{wide:?}");
    for (w, n) in wide.iter().zip(&narrow) {
        assert_eq!(*n, if *w <= 3 { *w } else { 0 }, "{wide:?} / {narrow:?}");
    }
}

/// The CPU ensemble's Lyapunov spectrum of a model against the
/// reference's, cell by cell: the same exponents (to 1e-3 per unit time)
/// and the same directions removed by sliding (−∞).
#[test]
fn the_ensembles_spectrum_of_a_model_matches_the_reference() {
    use slidemap::ensemble::model::ModelJob;
    let sys = System::shipped("coulomb_oscillator").unwrap();
    let (kf, kz) = (
        sys.param_index("F").unwrap(),
        sys.param_index("zeta").unwrap(),
    );
    let cells = [
        (0.0, 0.1),
        (0.24, 0.0),
        (0.48, 0.1),
        (0.72, 0.0),
        (1.2, 0.1),
    ];
    let params: Vec<Vec<f64>> = cells
        .iter()
        .map(|&(f, z)| {
            let mut p = sys.defaults();
            p[kf] = f;
            p[kz] = z;
            p
        })
        .collect();
    let period = std::f64::consts::TAU / sys.defaults()[sys.param_index("omega").unwrap()];
    let job = ModelJob {
        system: &sys,
        params: params.clone(),
        x0: vec![vec![0.1, 0.0]],
        steps: vec![period / 128.0; params.len()],
        transient_steps: 10 * 128,
        window_steps: 10 * 128,
        strobe_every: 128,
        event_cap: 8,
        period_max: 16,
        lyapunov: true,
        precision: slidemap::Precision::F64,
    };
    let want: Vec<Vec<f64>> = params
        .iter()
        .map(|p| {
            let mut r = SystemRun::new(&sys, p.clone(), 10.0 * period, 20.0 * period).unwrap();
            r.x0 = vec![0.1, 0.0];
            r.lyapunov = true;
            r.integrate().unwrap().exponents.unwrap()
        })
        .collect();
    // The CPU ensemble carries its tangents in f64 whatever its precision;
    // the wgpu kernel carries them in its own.
    let mut runs = vec![("cpu-f64", 1e-3, job.run(&slidemap::Silent).unwrap())];
    match crate::common::gpu() {
        Some(gpu) => {
            for (precision, limit) in [
                (slidemap::Precision::F64, 1e-3),
                (slidemap::Precision::F32, 1e-3),
            ] {
                if precision == slidemap::Precision::F64 && !gpu.supports_f64 {
                    crate::common::skipped("wgpu-f64 spectrum of a model: no SHADER_F64");
                    continue;
                }
                let j = ModelJob {
                    precision,
                    ..job.clone()
                };
                let label = if precision == slidemap::Precision::F64 {
                    "wgpu-f64"
                } else {
                    "wgpu-f32"
                };
                runs.push((label, limit, gpu.run_model(&j, &slidemap::Silent).unwrap()));
            }
        }
        None => crate::common::skipped("the wgpu spectrum of a model: no adapter"),
    }
    for (label, limit, got) in runs {
        let mut far = 0.0f64;
        for (i, want) in want.iter().enumerate() {
            let have = got[i].exponents.clone().unwrap();
            for (a, b) in have.iter().zip(want) {
                let same = (a.is_infinite() && a == b) || (a - b).abs() < limit;
                if a.is_finite() {
                    far = far.max((a - b).abs());
                }
                assert!(
                    same,
                    "{label} {:?}: ensemble {have:?}, reference {want:?}",
                    cells[i]
                );
            }
        }
        eprintln!("{label}: the spectrum within {far:.2e} of the reference's");
    }
}

/// The book's first model file reads, and the mistake it shows is refused
/// as the book says.
#[test]
fn the_books_model_file_reads_and_its_mistake_is_refused_as_shown() {
    let page =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/guide/models.md"))
            .unwrap();
    let start = page.find("```toml\n").unwrap() + "```toml\n".len();
    let text = &page[start..start + page[start..].find("```").unwrap()];
    let sys = System::parse("oscillator", "oscillator.toml", text.as_bytes()).unwrap();
    assert_eq!(sys.dimension(), 2);
    let typo = text.replace("\"-x1 + cos(omega*t) + F\"", "\"-x1 + cos(omgea*t) + F\"");
    let err = System::parse("oscillator", "oscillator.toml", typo.as_bytes())
        .unwrap_err()
        .to_string();
    let shown = page
        .lines()
        .find(|l| l.contains("error: oscillator.toml:"))
        .unwrap()
        .trim();
    assert_eq!(format!("error: {err}"), shown);
}

/// `slidemap boundary --model` bisects the changes of regime with the
/// reference: from rest at x = 0 the Coulomb oscillator sticks for ever
/// exactly where its friction F reaches the forcing's amplitude a = 1.
#[test]
fn a_models_boundary_lands_on_its_exact_value() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("boundary");
    let assert = crate::common::slidemap()
        .args([
            "boundary",
            "--model",
            "coulomb_oscillator",
            "--param",
            "F=0.8:1.2:5",
        ])
        .args([
            "--transient",
            "300",
            "--window",
            "60",
            "--tol",
            "1e-7",
            "--json",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let report: serde_json::Value = serde_json::from_slice(&assert.get_output().stdout).unwrap();
    let last = report["boundaries"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    assert_eq!(last["to"], "stick");
    let (lo, hi) = (last["lo"].as_f64().unwrap(), last["hi"].as_f64().unwrap());
    assert!(lo <= 1.0 && 1.0 <= hi && hi - lo <= 1e-7, "{lo} {hi}");
    assert!(out.join("boundary.csv").is_file());
}

/// Which path a `--model` takes: the paper's file unchanged runs compiled
/// (a `sweep` folder, as without `--model`; `tests/golden.rs` checks its
/// bytes), a copy with one comment more and the paper's file with a flag
/// only the run-time path has run there (a `model-sweep` folder), and
/// `--backlash` beside a model file is refused.
#[test]
fn the_papers_file_runs_compiled_and_any_other_text_at_run_time() {
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("mine.toml");
    let paper = System::paper();
    std::fs::write(&copy, format!("{}\n# my copy\n", paper.text)).unwrap();
    let command = |model: &std::ffi::OsStr, extra: &[&str], out: &std::path::Path| {
        crate::common::slidemap()
            .arg("sweep")
            .arg("--model")
            .arg(model)
            .args(["--x", "fs=0:3:4", "--y", "f0=2:5:3"])
            .args([
                "--transient",
                "3.141592653589793",
                "--window",
                "3.141592653589793",
            ])
            .args(["--backend", "cpu", "--format", "csv"])
            .args(extra)
            .arg("--out")
            .arg(out)
            .assert()
            .success();
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        record["command"].as_str().unwrap().to_string()
    };
    let named = std::ffi::OsStr::new("relative_rotation");
    assert_eq!(command(named, &[], &dir.path().join("a")), "sweep");
    assert_eq!(
        command(copy.as_os_str(), &[], &dir.path().join("b")),
        "model-sweep"
    );
    assert_eq!(
        command(named, &["--period-max", "16"], &dir.path().join("c")),
        "model-sweep"
    );
    let assert = crate::common::slidemap()
        .args([
            "sweep",
            "--model",
            "relative_rotation",
            "--backlash",
            "deadzone",
        ])
        .assert()
        .failure();
    crate::common::one_error(
        &String::from_utf8_lossy(&assert.get_output().stderr),
        &["--backlash", "relative_rotation_deadzone"],
    );
}

/// The model map reader trusts no row order: rows shuffled read back to
/// the same map, and a row of a cell outside the grid, a cell twice, or
/// a row whose axis value is not its cell's is refused, naming the row.
#[test]
fn a_model_maps_reader_places_every_row_and_refuses_a_misplaced_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    crate::common::slidemap()
        .args(["sweep", "--model", "coulomb_oscillator", "--x", "F=0:1.2:4"])
        .args([
            "--y",
            "omega=0.4:0.8:3",
            "--transient",
            "30",
            "--window",
            "10",
        ])
        .args(["--format", "csv", "--out"])
        .arg(&out)
        .assert()
        .success();
    let csv = out.join("map.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let (header, rows) = text.split_once('\n').unwrap();
    let rows: Vec<&str> = rows.lines().collect();
    let original = slidemap::study::model_map::open(&out).unwrap().outcomes;
    let write = |rows: &[String]| {
        std::fs::write(&csv, format!("{header}\n{}\n", rows.join("\n"))).unwrap();
    };
    let mut shuffled: Vec<String> = rows.iter().rev().map(|r| r.to_string()).collect();
    shuffled.swap(0, 5);
    write(&shuffled);
    assert_eq!(
        slidemap::study::model_map::open(&out).unwrap().outcomes,
        original
    );
    let refused = |rows: Vec<String>, needle: &str| {
        write(&rows);
        let e = slidemap::study::model_map::open(&out)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains(needle), "{e}");
    };
    let mut twice: Vec<String> = rows.iter().map(|r| r.to_string()).collect();
    twice[1] = twice[0].clone();
    refused(twice, "row 2 is a second row of cell (0, 0)");
    let mut outside: Vec<String> = rows.iter().map(|r| r.to_string()).collect();
    let mut fields: Vec<&str> = outside[0].split(',').collect();
    fields[2] = "9";
    outside[0] = fields.join(",");
    refused(outside, "row 1 names cell (9, 0), outside the 4 by 3 grid");
    let mut moved: Vec<String> = rows.iter().map(|r| r.to_string()).collect();
    let mut fields: Vec<&str> = moved[0].split(',').collect();
    fields[0] = "0.5";
    moved[0] = fields.join(",");
    refused(moved, "row 1 has F = 0.5");
    refused(
        rows[1..].iter().map(|r| r.to_string()).collect(),
        "cell (0, 0) has no row",
    );
}

/// The wgpu kernel's spectrum of a three-state model agrees with the CPU
/// ensemble's, cell for cell: the paper's file (forced, sticking cells
/// among them, whose direction across Σ is removed) and the relay system
/// (autonomous, re-orthonormalised every time unit).
#[test]
fn the_wgpu_spectrum_of_a_model_matches_the_cpu_ensembles() {
    use slidemap::ensemble::model::ModelJob;
    let Some(gpu) = crate::common::gpu() else {
        return;
    };
    for (name, axis, values, steps, strobe, (transient, window)) in [
        (
            "relative_rotation",
            "fs",
            vec![0.5, 1.5, 2.5, 3.0],
            std::f64::consts::TAU / 10.0 / 64.0,
            64,
            (20 * 64, 20 * 64),
        ),
        (
            "relay_feedback",
            "sigma",
            vec![0.8, 1.0, 1.2],
            1e-3,
            0,
            (2000, 4000),
        ),
    ] {
        let sys = System::shipped(name).unwrap();
        let k = sys.param_index(axis).unwrap();
        let params: Vec<Vec<f64>> = values
            .iter()
            .map(|&v| {
                let mut p = sys.defaults();
                p[k] = v;
                p
            })
            .collect();
        let job = ModelJob {
            system: &sys,
            params: params.clone(),
            x0: vec![sys.start.clone()],
            steps: vec![steps; params.len()],
            transient_steps: transient,
            window_steps: window,
            strobe_every: strobe,
            event_cap: 8,
            period_max: 16,
            lyapunov: true,
            precision: slidemap::Precision::F64,
        };
        let cpu = job.run(&slidemap::Silent).unwrap();
        let mut precisions = vec![slidemap::Precision::F32];
        if gpu.supports_f64 {
            precisions.insert(0, slidemap::Precision::F64);
        }
        for precision in precisions {
            let j = ModelJob {
                precision,
                ..job.clone()
            };
            let got = gpu.run_model(&j, &slidemap::Silent).unwrap();
            let mut far = 0.0f64;
            for (i, (g, c)) in got.iter().zip(&cpu).enumerate() {
                let (g, c) = (g.exponents.clone().unwrap(), c.exponents.clone().unwrap());
                for (a, b) in g.iter().zip(&c) {
                    assert!(
                        (a.is_infinite() && a == b) || (a - b).abs() < 1e-3,
                        "{name} {axis} = {}, wgpu-{}: {g:?}, cpu-f64 {c:?}",
                        values[i],
                        precision.name()
                    );
                    if a.is_finite() {
                        far = far.max((a - b).abs());
                    }
                }
            }
            eprintln!(
                "{name} on wgpu-{}: within {far:.2e} of the CPU ensemble",
                precision.name()
            );
        }
    }
}

/// A model map's folder is not replaced by the map of another model or of
/// other settings (a rerun of its own settings replaces it), unless
/// `--overwrite` is given; the refusal names what differs.
#[test]
fn a_model_map_of_another_model_is_not_replaced_without_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map");
    let sweep = |model: &str, x: &str, extra: &[&str]| {
        let mut c = crate::common::slidemap();
        c.args(["sweep", "--model", model, "--x", x, "--y", "omega=0.9:1:3"])
            .args(["--transient", "10", "--window", "10", "--out"])
            .arg(&out)
            .args(extra);
        c.assert()
    };
    sweep("coulomb_oscillator", "F=0:1:4", &[]).success();
    let before = crate::common::hash_tree(&out);
    sweep("coulomb_oscillator", "F=0:1:4", &[]).success();
    for (model, x, why) in [
        (
            "stribeck_belt",
            "A=1:10:4",
            "holds the map of the model 'coulomb_oscillator'",
        ),
        (
            "coulomb_oscillator",
            "F=0:1:5",
            "another configuration (--x F=0:1:4 there, F=0:1:5 here",
        ),
    ] {
        let refused = sweep(model, x, &[]).failure();
        crate::common::one_error(
            &String::from_utf8_lossy(&refused.get_output().stderr),
            &[why, "--overwrite"],
        );
        let after = crate::common::hash_tree(&out);
        assert_eq!(
            after.keys().collect::<Vec<_>>(),
            before.keys().collect::<Vec<_>>()
        );
        assert_eq!(
            after.get(std::path::Path::new("map.parquet")),
            before.get(std::path::Path::new("map.parquet"))
        );
    }
    sweep("stribeck_belt", "A=1:10:4", &["--overwrite"]).success();
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(record["config"]["model"]["id"], "stribeck_belt");
}

/// Over a map of two parameters, a model's boundary search finds the
/// Coulomb oscillator's permanent stick from rest at F = a = 1 in every
/// row, whatever the forcing's frequency, and the explore page draws its
/// points over a model map of the same plane.
#[test]
fn a_models_boundary_on_a_map_finds_the_stick_in_every_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("boundary");
    let stdout = ran(
        "boundary --model coulomb_oscillator --x F=0.6:1.4:5 --y omega=0.4:1:4 --transient 100 --window 40 --tol 1e-6 --json",
        &out,
    );
    let report: serde_json::Value = serde_json::from_slice(&stdout).unwrap();
    let boundaries = report["boundaries"].as_array().unwrap();
    let stick: Vec<&serde_json::Value> = boundaries
        .iter()
        .filter(|b| b["to"] == "stick" && b["along"] == "F")
        .collect();
    let rows: Vec<f64> = stick.iter().map(|b| b["at"].as_f64().unwrap()).collect();
    assert_eq!(rows, [0.4, 0.6, 0.8, 1.0], "{boundaries:?}");
    for b in &stick {
        let (lo, hi) = (b["lo"].as_f64().unwrap(), b["hi"].as_f64().unwrap());
        assert!(lo <= 1.0 && 1.0 <= hi && hi - lo <= 1e-6, "{b}");
    }
    let table = std::fs::read_to_string(out.join("boundary.csv")).unwrap();
    assert!(
        table.starts_with("F,omega,along,lo,hi,from,to\n"),
        "{table}"
    );
    assert_eq!(table.lines().count(), boundaries.len() + 1);
    // The page over a model map of the plane takes the points.
    let map = dir.path().join("map");
    ran(
        "sweep --model coulomb_oscillator --x F=0.6:1.4:9 --y omega=0.4:1:4 --transient 30 --window 10",
        &map,
    );
    let served = crate::explore::Served::start(&map, &["--boundary".as_ref(), out.as_os_str()]);
    let drawn = served.json("/api/map", "id=0")["boundary"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(drawn, boundaries.len());
    // And over the same map computed by `explore --model` itself.
    let words = "--model coulomb_oscillator --x F=0.6:1.4:9 --y omega=0.4:1:4 --transient 30 --window 10 --boundary";
    let mut args: Vec<&std::ffi::OsStr> = words.split(' ').map(std::ffi::OsStr::new).collect();
    args.push(out.as_os_str());
    let computed = crate::explore::Served::computing(&args);
    let described = computed.json("/api/map", "id=0");
    assert_eq!(described["model"]["id"], "coulomb_oscillator");
    assert_eq!(
        described["boundary"].as_array().unwrap().len(),
        boundaries.len()
    );
    assert_eq!(
        computed.json("/api/view", "id=0&obs=regime")["png"],
        served.json("/api/view", "id=0&obs=regime")["png"]
    );
}

/// The paper's files shard and merge as the built-in engine's maps do: a
/// shard of the dead zone is refused in a folder of the cubic fit's
/// parts, `merge --model` refuses parts of the other law and any model
/// file's (whose maps have no parts), and merges its own.
#[test]
fn the_papers_files_shard_and_merge_and_refuse_another_models_parts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sharded");
    let shard = |model: &str, k: usize| {
        let mut c = crate::common::slidemap();
        c.args([
            "sweep", "--model", model, "--x", "fs=0:3:8", "--y", "f0=2:5:8",
        ])
        .args([
            "--transient",
            "6.283185307179586",
            "--window",
            "3.141592653589793",
        ])
        .args(["--tile", "4", "--shard", &format!("{k}/2"), "--out"])
        .arg(&out);
        c.assert()
    };
    shard("relative_rotation", 0).success();
    let refused = shard("relative_rotation_deadzone", 1).failure();
    crate::common::one_error(
        &String::from_utf8_lossy(&refused.get_output().stderr),
        &["another configuration", "deadzone"],
    );
    shard("relative_rotation", 1).success();
    let merge = |model: &str| {
        let mut c = crate::common::slidemap();
        c.args(["merge", "--model", model]).arg(&out);
        c.assert()
    };
    for (model, why) in [
        (
            "relative_rotation_deadzone",
            "the cubic backlash law, not of --model",
        ),
        (
            "stribeck_belt",
            "its parts are of the paper's system, not of --model 'stribeck_belt'",
        ),
    ] {
        let refused = merge(model).failure();
        crate::common::one_error(
            &String::from_utf8_lossy(&refused.get_output().stderr),
            &[why],
        );
        assert!(!out.join("map.parquet").exists());
    }
    merge("relative_rotation").success();
    let (config, table) = slidemap::open_map(&out).unwrap();
    assert_eq!(config.backlash, slidemap::Backlash::Cubic);
    assert_eq!(table.rows(), 64);
}

/// A model file's map in tiles: three shards and a merge write the very
/// table and figures of the whole-map run; a rerun resumes, computing only
/// the tile that is gone; a resume or a shard of another model, a merge
/// with a part of another model, and a merge under another `--model` are
/// refused, each saying so, with nothing written.
#[test]
fn a_model_files_map_shards_resumes_and_merges_and_refuses_another_models_tiles() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, sharded, other) = (
        dir.path().join("whole"),
        dir.path().join("sharded"),
        dir.path().join("other"),
    );
    let sweep = |model: &str, out: &std::path::Path, extra: &[&str]| {
        let mut c = crate::common::slidemap();
        c.args(["sweep", "--model", model, "--x", "omega=0.5:2:9"])
            .args(["--y", "F=0:0.6:7", "--transient", "10", "--window", "10"])
            .args(["--tile", "4x3", "--out"])
            .arg(out)
            .args(extra);
        c.assert()
    };
    let stdout =
        |a: &crate::common::Assert| String::from_utf8_lossy(&a.get_output().stdout).into_owned();
    let stderr =
        |a: &crate::common::Assert| String::from_utf8_lossy(&a.get_output().stderr).into_owned();
    let done = sweep("coulomb_oscillator", &whole, &[]).success();
    assert!(
        stdout(&done).contains("in 9 tiles (9 computed, 0 already done)"),
        "{}",
        stdout(&done)
    );
    for k in 0..3 {
        let shard = format!("{k}/3");
        let ran = sweep("coulomb_oscillator", &sharded, &["--shard", &shard]).success();
        assert!(
            stdout(&ran).contains(&format!("shard {k}/3 of 9 tiles done")),
            "{}",
            stdout(&ran)
        );
        assert!(!sharded.join("map.parquet").exists());
    }
    // A shard of another model is refused, and so is a merge with a part
    // of another model's map in it.
    let copy = dir.path().join("copy.toml");
    let text = std::fs::read_to_string("models/coulomb_oscillator.toml").unwrap();
    std::fs::write(&copy, format!("# a copy\n{text}")).unwrap();
    let refused = sweep(copy.to_str().unwrap(), &sharded, &["--shard", "1/3"]).failure();
    crate::common::one_error(
        &stderr(&refused),
        &[
            "holds the map of the model 'coulomb_oscillator'",
            "not of 'copy'",
        ],
    );
    sweep(copy.to_str().unwrap(), &other, &["--shard", "1/3"]).success();
    let part = |d: &std::path::Path| d.join("parts").join("tile-000004.parquet");
    let ours = std::fs::read(part(&sharded)).unwrap();
    std::fs::copy(part(&other), part(&sharded)).unwrap();
    let merge = |extra: &[&str]| {
        let mut c = crate::common::slidemap();
        c.arg("merge").arg(&sharded).args(extra);
        c.assert()
    };
    let refused = merge(&[]).failure();
    crate::common::one_error(
        &stderr(&refused),
        &[
            "tile-000004.parquet is a tile of the model 'copy'",
            "not of this map's model 'coulomb_oscillator'",
        ],
    );
    assert!(!sharded.join("map.parquet").exists());
    std::fs::write(part(&sharded), ours).unwrap();
    let refused = merge(&["--model", "stribeck_belt"]).failure();
    crate::common::one_error(
        &stderr(&refused),
        &[
            "its parts are of the model 'coulomb_oscillator'",
            "not of --model 'stribeck_belt'",
        ],
    );
    merge(&["--model", "coulomb_oscillator"]).success();
    for file in ["map.parquet", "regime.png", "sliding.png"] {
        assert_eq!(
            std::fs::read(sharded.join(file)).unwrap(),
            std::fs::read(whole.join(file)).unwrap(),
            "{file}"
        );
    }
    let merged = slidemap::study::model_map::open(&sharded).unwrap();
    assert_eq!(
        merged.outcomes,
        slidemap::study::model_map::open(&whole).unwrap().outcomes
    );
    // A resume computes only the tile that is gone, to the same table; one
    // of another model is refused.
    let table = std::fs::read(whole.join("map.parquet")).unwrap();
    std::fs::remove_file(part(&whole)).unwrap();
    let resumed = sweep("coulomb_oscillator", &whole, &[]).success();
    assert!(
        stdout(&resumed).contains("(1 computed, 8 already done)"),
        "{}",
        stdout(&resumed)
    );
    assert_eq!(std::fs::read(whole.join("map.parquet")).unwrap(), table);
    let before = crate::common::hash_tree(&whole);
    let refused = sweep(copy.to_str().unwrap(), &whole, &[]).failure();
    crate::common::one_error(
        &stderr(&refused),
        &["holds the map of the model 'coulomb_oscillator'", "'copy'"],
    );
    assert_eq!(crate::common::hash_tree(&whole), before);
    // A map an earlier build wrote whole (its run.json and the files it
    // lists, no manifest): replaced by a rerun of its settings, unless the
    // folder holds files it does not list.
    std::fs::remove_file(whole.join("manifest.json")).unwrap();
    std::fs::remove_dir_all(whole.join("parts")).unwrap();
    std::fs::write(whole.join("mine.txt"), "notes").unwrap();
    let before = crate::common::hash_tree(&whole);
    let refused = sweep("coulomb_oscillator", &whole, &[]).failure();
    crate::common::one_error(
        &stderr(&refused),
        &["written whole by an earlier slidemap", "(mine.txt)"],
    );
    assert_eq!(crate::common::hash_tree(&whole), before);
    std::fs::remove_file(whole.join("mine.txt")).unwrap();
    sweep("coulomb_oscillator", &whole, &[]).success();
    assert!(whole.join("manifest.json").is_file());
    assert_eq!(std::fs::read(whole.join("map.parquet")).unwrap(), table);
}

/// A model loaded at run time steps on its tapes compiled to machine code
/// (`core::system::native`), with the interpreter's results exactly: every
/// outcome of a map of each shipped model (and of a copy of the paper's
/// file) in f32 and f64, with and without the Lyapunov spectrum, over more
/// lanes than a block has.
#[test]
fn a_run_time_models_compiled_tapes_map_as_its_interpreted_tapes() {
    use slidemap::ensemble::model::ModelJob;
    use slidemap::Precision;
    let paper = System::paper();
    let copy = System::parse(
        "copy",
        "copy.toml",
        format!("{}\n# a copy\n", paper.text).as_bytes(),
    )
    .unwrap();
    let cases = [
        (copy, "fs", 0.0, 3.0),
        (
            System::shipped("coulomb_oscillator").unwrap(),
            "F",
            0.0,
            1.0,
        ),
        (
            System::shipped("stribeck_belt").unwrap(),
            "epsilon",
            0.0,
            1.0,
        ),
        (
            System::shipped("relay_feedback").unwrap(),
            "sigma",
            0.5,
            1.5,
        ),
    ];
    for (sys, vary, lo, hi) in cases {
        let k = sys.param_index(vary).unwrap();
        let count = 70;
        let params: Vec<Vec<f64>> = (0..count)
            .map(|i| {
                let mut p = sys.defaults();
                p[k] = lo + (hi - lo) * i as f64 / (count - 1) as f64;
                p
            })
            .collect();
        let mut s = Vec::new();
        let (steps, strobe) = match sys.period(&params[0], &mut s) {
            Some(_) => (
                params
                    .iter()
                    .map(|p| sys.period(p, &mut s).unwrap() / 64.0)
                    .collect(),
                64,
            ),
            None => (vec![1.0 / 256.0; count], 0),
        };
        let interpreted = sys.clone();
        interpreted.keep_interpreted();
        for lyapunov in [false, true] {
            for precision in [Precision::F32, Precision::F64] {
                let job = |system| ModelJob {
                    system,
                    params: params.clone(),
                    x0: vec![sys.start.clone()],
                    steps: steps.clone(),
                    transient_steps: 640,
                    window_steps: if lyapunov { 320 } else { 1280 },
                    strobe_every: strobe,
                    event_cap: 8,
                    period_max: 16,
                    lyapunov,
                    precision,
                };
                let compiled = job(&sys);
                assert!(
                    compiled.compile().starts_with("compiled"),
                    "{}: {}",
                    sys.id,
                    compiled.compile()
                );
                let a = compiled.run(&slidemap::Silent).unwrap();
                let b = job(&interpreted).run(&slidemap::Silent).unwrap();
                assert!(job(&interpreted).compile().starts_with("interpreted"));
                assert_eq!(a, b, "{} ({precision:?}, lyapunov {lyapunov})", sys.id);
                // The map does something: more than one outcome.
                assert!(a.windows(2).any(|w| w[0] != w[1]), "{}", sys.id);
            }
        }
    }
}

/// The compiled tapes are cached, and where no compiler is found the
/// model runs on its interpreted tapes to the same map; `bench` says which.
#[test]
fn a_models_compiled_tapes_are_cached_and_without_rustc_it_is_interpreted() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    // The binary with the test's cache, and the compiler `rustc` names
    // (None: the one it finds).
    let command = |rustc: Option<&str>| {
        let mut c = crate::common::slidemap();
        c.env("SLIDEMAP_CACHE", &cache)
            .env_remove("SLIDEMAP_NATIVE");
        match rustc {
            Some(r) => c.env("RUSTC", r),
            None => c.env_remove("RUSTC"),
        };
        c
    };
    let bench = |rustc: Option<&str>, out: &str| -> String {
        let assert = command(rustc)
            .args([
                "bench",
                "--model",
                "stribeck_belt",
                "--cpu-only",
                "--no-simt",
            ])
            .args(["--x", "omega=0.8:1.2:4", "--y", "epsilon=0:1:3"])
            .arg("--out")
            .arg(dir.path().join(out))
            .assert()
            .success();
        String::from_utf8_lossy(&assert.get_output().stdout).into_owned()
    };
    let first = bench(None, "a");
    assert!(first.contains("compiled tapes ("), "{first}");
    assert!(!first.contains("cached"), "{first}");
    let again = bench(None, "b");
    assert!(again.contains("compiled tapes (cached)"), "{again}");
    let without = bench(Some("/nonexistent/rustc"), "c");
    assert!(
        without.contains("interpreted tapes (/nonexistent/rustc could not be run"),
        "{without}"
    );
    let sweep = |rustc: Option<&str>, out: &str| -> Vec<u8> {
        command(rustc)
            .args(["sweep", "--model", "stribeck_belt", "--backend", "cpu"])
            .args(["--x", "omega=0.8:1.2:5", "--y", "epsilon=0:1:4"])
            .arg("--out")
            .arg(dir.path().join(out))
            .assert()
            .success();
        std::fs::read(dir.path().join(out).join("map.parquet")).unwrap()
    };
    assert_eq!(sweep(None, "d"), sweep(Some("/nonexistent/rustc"), "e"));
}
