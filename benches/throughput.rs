//! Criterion benches: instance-steps per second of each backend and
//! precision at three grid sizes, so that scaling is visible. The horizon is
//! short (20 periods of 64 steps) to keep a bench run to minutes.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use slidemap::ensemble::{gpu::GpuContext, Job};
use slidemap::model::{Backlash, Params};
use slidemap::observe::Horizon;
use slidemap::validate::available_backends;
use std::time::Duration;

fn grid_job(n: usize) -> Job {
    let base = Params::default();
    let mut instances = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let fs = 3.0 * i as f64 / (n - 1) as f64;
            let f0 = 2.0 + 3.0 * j as f64 / (n - 1) as f64;
            instances.push(Params { fs, f0, ..base });
        }
    }
    let horizon = Horizon {
        transient_periods: 10,
        window_periods: 10,
    };
    Job::new(instances, Backlash::Cubic, horizon, 64).expect("valid job")
}

fn throughput(c: &mut Criterion) {
    let backends = available_backends(GpuContext::new().ok().flatten());
    let mut group = c.benchmark_group("instance_steps");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_secs(1));
    for n in [32usize, 64, 128] {
        let job = grid_job(n);
        group.throughput(Throughput::Elements(job.instance_steps()));
        for b in &backends {
            b.run(&job, &|_| {}).expect("warm-up run"); // builds pipelines outside the timing
            group.bench_with_input(
                BenchmarkId::new(b.label(), format!("{n}x{n}")),
                &job,
                |bench, job| bench.iter(|| b.run(job, &|_| {}).expect("run")),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
