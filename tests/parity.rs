//! Parity: every ensemble backend and precision against the reference
//! integrator, and wgpu against the native backend at the same precision.
//! The scenarios are written once and run for each backend with its own
//! tolerance; the tolerances come from `slidemap validate` measurements
//! (see README, "Validation").

use crate::common;

use slidemap::core::model::Backlash;
use slidemap::core::observe::{Observables, Regime};
use slidemap::ensemble::cpu::CpuBackend;
use slidemap::ensemble::gpu::GpuBackend;
use slidemap::ensemble::{Backend, Precision};
use slidemap::reference::Run;
use slidemap::study::validate::{compare, reference_observables, Tolerance, PAPER_POINTS};

/// The paper's points and a coarse 6 x 6 grid over the default map.
fn scenario() -> Vec<(f64, f64)> {
    let mut pts = common::grid(6);
    pts.extend(PAPER_POINTS);
    pts
}

fn against_reference(backend: &dyn Backend, backlash: Backlash) {
    let pts = scenario();
    let mut job = common::job(&pts, 200.0, 100.0);
    job.backlash = backlash;
    let reference = reference_observables(&job, Run::paper_solver).unwrap();
    let obs = backend.run(&job, &|_| {}).unwrap();
    let c = compare(
        &backend.label(),
        "reference",
        &obs,
        &reference,
        PAPER_POINTS.len(),
    );
    let failures = c.failures(&Tolerance::for_precision(backend.precision(), job.backlash));
    assert!(failures.is_empty(), "{failures:?}\n{c:?}");
    // The paper's qualitative results (for its cubic backlash) hold on
    // every backend.
    if backlash == Backlash::Cubic {
        let at = |fs: f64, f0: f64| -> &Observables {
            &obs[pts.iter().position(|&p| p == (fs, f0)).unwrap()]
        };
        assert_eq!(at(1.2, 3.0).regime, Regime::Slip);
        assert!(at(1.5, 3.0).duty < at(1.8, 3.0).duty);
        assert_eq!(at(2.5, 3.0).regime, Regime::Stick);
    }
    assert!(
        obs.iter().all(|o| !o.flags.any()),
        "flagged instances: {:?}",
        obs.iter().filter(|o| o.flags.any()).count()
    );
}

#[test]
fn cpu_f32_matches_reference() {
    against_reference(
        &CpuBackend {
            precision: Precision::F32,
        },
        Backlash::Cubic,
    );
}

#[test]
fn cpu_f64_matches_reference() {
    against_reference(
        &CpuBackend {
            precision: Precision::F64,
        },
        Backlash::Cubic,
    );
}

#[test]
fn cpu_matches_reference_with_deadzone_backlash() {
    against_reference(
        &CpuBackend {
            precision: Precision::F32,
        },
        Backlash::Deadzone,
    );
    against_reference(
        &CpuBackend {
            precision: Precision::F64,
        },
        Backlash::Deadzone,
    );
}

#[test]
fn wgpu_matches_reference_with_deadzone_backlash() {
    if let Some(ctx) = common::gpu() {
        against_reference(&GpuBackend::new(ctx, Precision::F32), Backlash::Deadzone);
    }
}

#[test]
fn wgpu_f32_matches_reference() {
    if let Some(ctx) = common::gpu() {
        against_reference(&GpuBackend::new(ctx, Precision::F32), Backlash::Cubic);
    }
}

#[test]
fn wgpu_f64_matches_reference() {
    if let Some(ctx) = common::gpu() {
        if !ctx.supports_f64 {
            eprintln!("skipping wgpu f64: {} has no SHADER_F64", ctx.describe());
            return;
        }
        against_reference(&GpuBackend::new(ctx, Precision::F64), Backlash::Cubic);
    }
}

/// Same algorithm, same precision: only rounding (and fused multiply-adds
/// on the device) separate wgpu from the native backend.
fn wgpu_against_cpu(precision: Precision, p95: f64) {
    let Some(ctx) = common::gpu() else { return };
    if precision == Precision::F64 && !ctx.supports_f64 {
        return;
    }
    let job = common::job(&common::grid(10), 100.0, 50.0);
    let gpu = GpuBackend::new(ctx, precision).run(&job, &|_| {}).unwrap();
    let cpu = CpuBackend { precision }.run(&job, &|_| {}).unwrap();
    let c = compare("wgpu", "cpu", &gpu, &cpu, 0);
    assert!(c.p95_duty <= p95 && c.regime_agreement >= 0.99, "{c:?}");
}

#[test]
fn wgpu_f32_matches_cpu_f32() {
    wgpu_against_cpu(Precision::F32, 1e-5);
}

#[test]
fn wgpu_f64_matches_cpu_f64() {
    wgpu_against_cpu(Precision::F64, 1e-12);
}

/// llvmpipe silently stops a shader's loops after 65,535 iterations per
/// invocation; one instance integrated for more steps than that must still
/// match the native backend (and report every step done).
#[test]
fn wgpu_runs_past_the_llvmpipe_loop_cap() {
    let Some(ctx) = common::gpu() else { return };
    let job = common::job(&[(1.5, 3.0)], 700.0, 50.0);
    assert!(job.total_steps() > 65_535);
    let gpu = GpuBackend::new(ctx, Precision::F32)
        .run(&job, &|_| {})
        .unwrap();
    let cpu = CpuBackend {
        precision: Precision::F32,
    }
    .run(&job, &|_| {})
    .unwrap();
    assert_eq!(gpu[0].regime, cpu[0].regime);
    assert!(
        (gpu[0].duty - cpu[0].duty).abs() < 1e-5,
        "{:?} vs {:?}",
        gpu[0],
        cpu[0]
    );
    assert!((gpu[0].x3_max - cpu[0].x3_max).abs() < 1e-4);
}

/// Grids larger than a chunk are split, and the pieces line up.
#[test]
fn wgpu_chunking_preserves_order() {
    let Some(ctx) = common::gpu() else { return };
    let job = common::job(&common::grid(12), 20.0, 10.0);
    let whole = GpuBackend::new(ctx.clone(), Precision::F32)
        .run(&job, &|_| {})
        .unwrap();
    let chunked = GpuBackend {
        ctx,
        precision: Precision::F32,
        chunk_limit: Some(64),
        subgroups: true,
    }
    .run(&job, &|_| {})
    .unwrap();
    assert_eq!(whole.len(), chunked.len());
    for (a, b) in whole.iter().zip(&chunked) {
        assert_eq!(a.duty.to_bits(), b.duty.to_bits());
        assert_eq!(a.regime, b.regime);
    }
}

/// At small fs the sliding region is thin and crossings are nearly tangent:
/// departures from Sigma too shallow for f32 to resolve once made the scheme
/// ping-pong between the two sides until the event cap. Nothing there may
/// hit the cap now, on any backend.
fn no_event_cap_near_tangency(backend: &dyn Backend) {
    let mut pts = Vec::new();
    for j in 0..12 {
        for i in 0..12 {
            pts.push((0.3 * i as f64 / 11.0, 2.5 + 0.7 * j as f64 / 11.0));
        }
    }
    let obs = backend
        .run(&common::job(&pts, 100.0, 50.0), &|_| {})
        .unwrap();
    let flagged: Vec<_> = pts
        .iter()
        .zip(&obs)
        .filter(|(_, o)| o.flags.any())
        .map(|(p, _)| *p)
        .collect();
    assert!(
        flagged.is_empty(),
        "{}: flagged at {flagged:?}",
        backend.label()
    );
}

#[test]
fn cpu_never_hits_the_event_cap_near_tangency() {
    no_event_cap_near_tangency(&CpuBackend {
        precision: Precision::F32,
    });
    no_event_cap_near_tangency(&CpuBackend {
        precision: Precision::F64,
    });
}

#[test]
fn wgpu_never_hits_the_event_cap_near_tangency() {
    if let Some(ctx) = common::gpu() {
        no_event_cap_near_tangency(&GpuBackend::new(ctx, Precision::F32));
    }
}

/// The 1-D diagram records (stick phases, Sigma hits, stroboscopic points)
/// agree between wgpu and the native backend.
#[test]
fn wgpu_records_match_cpu() {
    let Some(ctx) = common::gpu() else { return };
    let precision = if ctx.supports_f64 {
        Precision::F64
    } else {
        Precision::F32
    };
    let tol = if ctx.supports_f64 { 1e-9 } else { 1e-4 };
    let job = common::job(
        &[(1.5, 3.0), (1.8, 3.0), (1.2, 3.0), (2.5, 3.0), (1.5, 4.5)],
        200.0,
        100.0,
    );
    let gpu = GpuBackend::new(ctx, precision)
        .run_recorded(&job, &|_| {})
        .unwrap();
    let cpu = CpuBackend { precision }
        .run_recorded(&job, &|_| {})
        .unwrap();
    for ((_, g), (_, c)) in gpu.iter().zip(&cpu) {
        assert_eq!(g.stick.len(), c.stick.len());
        assert_eq!(g.sigma_hits.len(), c.sigma_hits.len());
        assert_eq!(g.strobe.len(), c.strobe.len());
        let pairs = g
            .stick
            .iter()
            .zip(&c.stick)
            .map(|(a, b)| (a.to_vec(), b.to_vec()));
        let hits = g
            .sigma_hits
            .iter()
            .zip(&c.sigma_hits)
            .map(|(a, b)| (a.to_vec(), b.to_vec()));
        let strobe = g
            .strobe
            .iter()
            .zip(&c.strobe)
            .map(|(a, b)| (a.to_vec(), b.to_vec()));
        for (a, b) in pairs.chain(hits).chain(strobe) {
            for (u, v) in a.iter().zip(&b) {
                assert!((u - v).abs() <= tol * (1.0 + v.abs()), "{a:?} vs {b:?}");
            }
        }
    }
}

/// The recorded stick phases match the reference's stick intervals.
#[test]
fn recorded_stick_phases_match_the_reference() {
    let job = common::job(&[(1.5, 3.0)], 200.0, 100.0);
    let (_, rec) = CpuBackend {
        precision: Precision::F64,
    }
    .run_recorded(&job, &|_| {})
    .unwrap()
    .remove(0);
    let p = job.instances[0];
    let period = p.period();
    let reference = Run::new(p, job.backlash, job.x0, job.horizon)
        .integrate()
        .unwrap();
    let t_end = job.horizon.total_periods() as f64 * period;
    // The last interval that ended inside the window (one still open at
    // the end of the window is not recorded by the ensemble).
    let last = *reference
        .stick_intervals(t_end)
        .iter()
        .rev()
        .find(|iv| iv.1 < t_end)
        .unwrap();
    let phase = |t: f64| t.rem_euclid(period);
    let got = *rec.stick.last().unwrap();
    // At 64 steps per period the event times carry the scheme's error.
    assert!(
        (got[0] - phase(last.0)).abs() < 1e-3 * period,
        "entry {got:?} vs {last:?}"
    );
    assert!(
        (got[1] - phase(last.1)).abs() < 1e-3 * period,
        "exit {got:?} vs {last:?}"
    );
}

/// The dead zone's kinks are located inside steps: in f64 the ensemble then
/// matches the reference about as closely as with the smooth cubic law
/// (measured p95 2.3e-6; stepping over the kinks gave 6.4e-5).
#[test]
fn deadzone_kinks_are_located_inside_steps() {
    let mut job = common::job(&scenario(), 200.0, 100.0);
    job.backlash = Backlash::Deadzone;
    let reference = reference_observables(&job, Run::paper_solver).unwrap();
    let obs = CpuBackend {
        precision: Precision::F64,
    }
    .run(&job, &|_| {})
    .unwrap();
    let c = compare("cpu-f64", "reference", &obs, &reference, PAPER_POINTS.len());
    assert!(c.p95_duty < 1e-5 && c.paper_point_duty < 1e-5, "{c:?}");
}

/// The kernel with subgroup operations (the lanes of a subgroup leave the
/// loop of plain steps together when one meets an event) and without (each
/// lane leaves alone) do the same arithmetic for every lane, so they agree
/// to the bit: both laws, both precisions the adapter has, with the
/// spectrum and with records.
#[test]
fn subgroups_do_not_change_any_result() {
    let Some(ctx) = common::gpu() else {
        common::skipped("subgroups on and off: no adapter");
        return;
    };
    if !ctx.subgroups {
        common::skipped("subgroups on and off: the adapter has no subgroup operations");
        return;
    }
    let mut precisions = vec![Precision::F32];
    if ctx.supports_f64 {
        precisions.push(Precision::F64);
    }
    let cells = |o: &Observables| -> Vec<String> { o.cells().map(|c| format!("{c:?}")).collect() };
    for precision in precisions {
        for backlash in [Backlash::Cubic, Backlash::Deadzone] {
            let mut job = common::job(&scenario(), 30.0, 20.0);
            job.backlash = backlash;
            job.lyapunov = true;
            let run = |subgroups: bool| {
                let backend = GpuBackend {
                    subgroups,
                    ..GpuBackend::new(ctx.clone(), precision)
                };
                (
                    backend.run(&job, &|_| {}).unwrap(),
                    backend.run_recorded(&job, &|_| {}).unwrap(),
                )
            };
            let (on, on_rec) = run(true);
            let (off, off_rec) = run(false);
            for (k, (a, b)) in on.iter().zip(&off).enumerate() {
                assert_eq!(
                    cells(a),
                    cells(b),
                    "{precision:?} {backlash:?}, instance {k}"
                );
            }
            for (k, (a, b)) in on_rec.iter().zip(&off_rec).enumerate() {
                assert_eq!(
                    format!("{:?}", a.1),
                    format!("{:?}", b.1),
                    "{precision:?} {backlash:?}, record {k}"
                );
            }
        }
    }
}
