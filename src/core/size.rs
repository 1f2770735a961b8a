//! The one place that sizes work before it starts: periods, steps,
//! instances, samples and the memory their results take, counted in u64
//! (or f64 where a user's number can be astronomically large) with
//! overflow checks. What cannot run gets a typed error with the size and
//! the limit; what is merely long is allowed.

/// Periods of one run (transient and window together): the tallies and
/// the GPU's counters are u32.
pub(crate) const MAX_PERIODS: u64 = u32::MAX as u64;
/// Steps of one instance: the GPU's step counter is u32.
pub(crate) const MAX_STEPS: u64 = u32::MAX as u64;
/// Steps per forcing period: the phase table has two reals per step.
pub(crate) const MAX_STEPS_PER_PERIOD: u64 = 1 << 20;
/// Rows of trace.csv (about 100 bytes each: 1e10 is a terabyte).
pub(crate) const MAX_SAMPLES: f64 = 1e10;

/// A number as a user reads it: whole numbers below 1e15 in full, others
/// in scientific notation.
fn shown(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Work that is too large to run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SizeError {
    /// A count beyond what the engine can hold.
    #[error("{what} = {value} gives {} {unit}; at most {} can run ({why})", shown(*size), shown(*limit))]
    TooMany {
        what: String,
        value: String,
        size: f64,
        unit: &'static str,
        limit: f64,
        why: &'static str,
    },
    /// Results that would not fit in memory.
    #[error("{what}: {count} instances need {need:.1} GiB for their results, and this machine has {have:.1} GiB available")]
    Memory {
        what: String,
        count: u64,
        need: f64,
        have: f64,
    },
    /// A shard's results that would not fit in memory.
    #[error("shard {shard}: its {count} instances need {need:.1} GiB for their results (the whole map's {whole} need {whole_need:.1} GiB), and this machine has {have:.1} GiB available")]
    ShardMemory {
        shard: String,
        count: u64,
        need: f64,
        whole: u64,
        whole_need: f64,
        have: f64,
    },
}

/// `size` against `limit`, as a [`SizeError::TooMany`] when it exceeds it
/// (or is not a number).
fn within(
    what: &str,
    value: String,
    size: f64,
    unit: &'static str,
    limit: f64,
    why: &'static str,
) -> Result<(), SizeError> {
    if size.is_nan() || size > limit {
        return Err(SizeError::TooMany {
            what: what.to_string(),
            value,
            size,
            unit,
            limit,
            why,
        });
    }
    Ok(())
}

/// Why periods are limited.
const PERIODS_WHY: &str = "periods are counted in 32 bits";

/// Whole forcing periods in `time` (rounded), or an error naming `what`.
pub(crate) fn periods(time: f64, period: f64, what: &str) -> Result<u64, SizeError> {
    let n = (time / period).round().max(0.0);
    let limit = MAX_PERIODS as f64;
    within(what, shown(time), n, "forcing periods", limit, PERIODS_WHY)?;
    Ok(n as u64)
}

/// A transient and a window of whole periods, together.
pub(crate) fn horizon(transient: u64, window: u64) -> Result<u64, SizeError> {
    let total = transient.saturating_add(window);
    let value = format!("{transient} + {window} periods");
    let what = "`transient` and `window` together";
    within(
        what,
        value,
        total as f64,
        "forcing periods",
        MAX_PERIODS as f64,
        PERIODS_WHY,
    )?;
    Ok(total)
}

/// Checks the steps of one instance: `periods` periods of `steps_per_period`.
pub(crate) fn steps(periods: u64, steps_per_period: u64) -> Result<u64, SizeError> {
    within(
        "steps per period",
        steps_per_period.to_string(),
        steps_per_period as f64,
        "steps per period",
        MAX_STEPS_PER_PERIOD as f64,
        "the phase table holds every step of a period",
    )?;
    let (p, limit) = (periods as f64, MAX_PERIODS as f64);
    within(
        "periods",
        periods.to_string(),
        p,
        "forcing periods",
        limit,
        PERIODS_WHY,
    )?;
    let total = periods.saturating_mul(steps_per_period);
    within(
        &format!("{periods} periods of {steps_per_period} steps"),
        total.to_string(),
        total as f64,
        "steps per instance",
        MAX_STEPS as f64,
        "the GPU counts an instance's steps in 32 bits",
    )?;
    Ok(total)
}

/// The product of counts (grid sides, values times initial states), or an
/// error if it overflows.
pub fn instances(what: &str, factors: &[usize]) -> Result<u64, SizeError> {
    factors
        .iter()
        .try_fold(1u64, |a, &f| a.checked_mul(f as u64))
        .ok_or_else(|| SizeError::TooMany {
            what: what.to_string(),
            value: factors
                .iter()
                .map(|f| f.to_string())
                .collect::<Vec<_>>()
                .join(" x "),
            size: factors.iter().map(|&f| f as f64).product(),
            unit: "instances",
            limit: u64::MAX as f64,
            why: "instances are counted in 64 bits",
        })
}

/// Checks that `count` results of `bytes` each fit in half the memory this
/// machine has available (where it says; Linux's MemAvailable).
pub(crate) fn results_fit(what: &str, count: u64, bytes: usize) -> Result<(), SizeError> {
    let need = count as f64 * bytes as f64;
    let have = available_memory().unwrap_or(u64::MAX) as f64;
    if need > 0.5 * have {
        let gib = (1u64 << 30) as f64;
        return Err(SizeError::Memory {
            what: what.to_string(),
            count,
            need: need / gib,
            have: have / gib,
        });
    }
    Ok(())
}

/// [`results_fit`] for shard `shard` of a map (`K/N`), which holds only
/// its own `count` results; the whole map's `whole` are named beside them.
pub(crate) fn shard_results_fit(
    shard: &str,
    count: u64,
    whole: u64,
    bytes: usize,
) -> Result<(), SizeError> {
    match results_fit(shard, count, bytes) {
        Err(SizeError::Memory { need, have, .. }) => Err(SizeError::ShardMemory {
            shard: shard.to_string(),
            count,
            need,
            whole,
            whole_need: whole as f64 * bytes as f64 / (1u64 << 30) as f64,
            have,
        }),
        r => r,
    }
}

/// Checks the rows a sampled time history would have.
pub(crate) fn samples(t_end: f64, dt_out: f64) -> Result<u64, SizeError> {
    let n = (t_end / dt_out).ceil() + 1.0;
    let why = "trace.csv would pass a terabyte";
    within("`dt_out`", shown(dt_out), n, "samples", MAX_SAMPLES, why)?;
    Ok(n as u64)
}

/// Bytes of memory available, from /proc/meminfo.
pub(crate) fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_their_limits() {
        assert_eq!(periods(100.0, 0.5, "`window`"), Ok(200));
        assert!(periods(1e300, 0.6, "`transient`").is_err());
        assert!(periods(f64::INFINITY, 0.6, "`transient`").is_err());
        assert_eq!(steps(477, 64), Ok(30528));
        assert!(steps(1 << 30, 64).is_err());
        assert!(steps(10, 1 << 31).is_err());
        assert_eq!(instances("grid", &[256, 256]), Ok(65536));
        assert!(instances("grid", &[usize::MAX, 2]).is_err());
        assert!(results_fit("grid", u64::MAX / 4, 200).is_err());
        assert!(results_fit("grid", 100, 200).is_ok());
        assert!(samples(300.0, 1e-300).is_err());
        assert_eq!(samples(1.0, 0.5), Ok(3));
    }
}
