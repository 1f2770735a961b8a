use slidemap::ensemble::{cpu::CpuBackend, gpu::*, Backend, Job, Precision};
use slidemap::model::*;
use slidemap::observe::*;

#[test]
fn scratch() {
    let ctx = GpuContext::new().unwrap().expect("adapter");
    println!("adapter {} f64 {}", ctx.describe(), ctx.supports_f64);
    let base = Params::default();
    let horizon = Horizon::from_times(200.0, 100.0, base.period());
    let pts = [
        (1.2, 3.0),
        (1.5, 3.0),
        (1.8, 3.0),
        (2.0, 3.0),
        (2.5, 3.0),
        (1.5, 3.5),
        (1.5, 4.0),
        (1.5, 4.5),
        (1.5, 4.6),
    ];
    let inst: Vec<Params> = pts
        .iter()
        .map(|&(fs, f0)| Params { fs, f0, ..base })
        .collect();
    let job = Job::new(inst.clone(), Backlash::Cubic, horizon, 64).unwrap();
    for prec in [Precision::F32, Precision::F64] {
        let g = GpuBackend {
            ctx: ctx.clone(),
            precision: prec,
            chunk_limit: None,
        }
        .run(&job, &|_| {})
        .unwrap();
        let c = CpuBackend { precision: prec }.run(&job, &|_| {}).unwrap();
        for i in 0..pts.len() {
            println!(
                "{:?} {:?} gpu {:.7} cpu {:.7} {} {} p {} {}",
                prec,
                pts[i],
                g[i].duty,
                c[i].duty,
                g[i].regime,
                c[i].regime,
                g[i].period,
                c[i].period
            );
        }
    }
    let n = 64usize;
    let mut inst = Vec::new();
    for i in 0..n {
        for j in 0..n {
            inst.push(Params {
                fs: 3.0 * i as f64 / (n - 1) as f64,
                f0: 2.0 + 3.0 * j as f64 / (n - 1) as f64,
                ..base
            });
        }
    }
    let job = Job::new(inst, Backlash::Cubic, horizon, 64).unwrap();
    for prec in [Precision::F32, Precision::F64] {
        let b = GpuBackend {
            ctx: ctx.clone(),
            precision: prec,
            chunk_limit: None,
        };
        b.run(
            &Job::new(vec![base], Backlash::Cubic, horizon, 64).unwrap(),
            &|_| {},
        )
        .unwrap();
        let t = std::time::Instant::now();
        let g = b.run(&job, &|_| {}).unwrap();
        let dt = t.elapsed().as_secs_f64();
        let c = CpuBackend { precision: prec }.run(&job, &|_| {}).unwrap();
        let mut d: Vec<f64> = g
            .iter()
            .zip(&c)
            .map(|(a, b)| (a.duty - b.duty).abs())
            .collect();
        d.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let regime_agree = g
            .iter()
            .zip(&c)
            .filter(|(a, b)| a.regime == b.regime)
            .count();
        println!("{:?} gpu {:.3e} steps/s ({dt:.2}s)  |dduty| med {:.2e} p95 {:.2e} max {:.2e} regime {}/{}", prec, job.instance_steps() as f64 / dt, d[d.len()/2], d[d.len()*95/100], d[d.len()-1], regime_agree, g.len());
    }
}
