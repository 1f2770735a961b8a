//! A zoomed sweep through the library's API: the chaotic corner of the
//! paper's map (fs in [2.4, 3], f0 in [2, 2.3]) at 32 x 32 instances with
//! the Lyapunov spectrum, its progress printed as it goes.
use slidemap::{Axis, Callback, SweepConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut config = SweepConfig {
        x: Axis::parse("fs=2.4:3:32")?,
        y: Axis::parse("f0=2:2.3:32")?,
        out: std::env::args().nth(1).unwrap_or("out/zoom".into()).into(),
        ..Default::default()
    };
    config.ensemble.scheme.lyapunov = true;
    config.ensemble.times.transient = 60.0;
    let progress = Callback::new(|stage: &str, done, total| {
        let end = if done == total { "\n" } else { "" };
        eprint!("\r{stage}: {:3}%{end}", 100 * done / total.max(1));
    });
    let report = slidemap::sweep(&config, &progress)?;
    let map = report.map.expect("a whole-map run");
    let lyapunov = map.lyapunov.expect("the spectrum was asked for");
    println!("{}", report.plan);
    println!(
        "lambda1 from {:.3} to {:.3}",
        lyapunov.lambda1_min, lyapunov.lambda1_max
    );
    println!("dynamics {:?}", lyapunov.dynamics);
    Ok(())
}
