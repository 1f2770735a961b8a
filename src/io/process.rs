//! Whether a process is alive, and when it started (which tells it from a
//! later process given the same PID): what decides whether a lock or a
//! leftover belongs to a run that is gone. And this process's CPU time,
//! which a benchmark divides by beside the wall time.

use std::fs;

/// When process `pid` started (clock ticks since boot, /proc/PID/stat's
/// 22nd field), which tells it from a later process given the same PID.
pub(crate) fn started(pid: u32) -> Option<u64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name, which is in parentheses; the
    // state is the first of them, the start time the 20th.
    stat.rsplit(')')
        .next()?
        .split_whitespace()
        .nth(19)?
        .parse()
        .ok()
}

/// Whether process `pid` is alive (Linux: it has a /proc entry and is not
/// a zombie, as a killed process is until it is reaped; elsewhere every
/// process is taken as alive, so nothing is removed by mistake).
pub(crate) fn alive(pid: u32) -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    let Ok(stat) = fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    let state = stat
        .rsplit(')')
        .next()
        .and_then(|r| r.split_whitespace().next());
    !matches!(state, Some("Z") | Some("X"))
}

/// The CPU time this process has used, user and system, of all its
/// threads (a software GPU's too, which run in it), in seconds.
pub(crate) fn cpu_seconds() -> f64 {
    cpu_seconds_of(libc::RUSAGE_SELF)
}

/// The CPU time, user and system, of `who` (`RUSAGE_SELF`: the process;
/// `RUSAGE_THREAD`: the calling thread), in seconds.
fn cpu_seconds_of(who: libc::c_int) -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a whole rusage into the pointer it is
    // given, which points at one; on failure it writes nothing, and the
    // zeroed value reads as 0 s.
    let usage = unsafe {
        libc::getrusage(who, usage.as_mut_ptr());
        usage.assume_init()
    };
    let time = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    time(usage.ru_utime) + time(usage.ru_stime)
}

/// A run's wall and CPU time from its start.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stopwatch {
    wall: std::time::Instant,
    cpu: f64,
}

impl Stopwatch {
    pub(crate) fn start() -> Self {
        Self {
            wall: std::time::Instant::now(),
            cpu: cpu_seconds(),
        }
    }

    /// The wall seconds and the CPU seconds (all threads) since the start.
    pub(crate) fn elapsed(&self) -> (f64, f64) {
        (
            self.wall.elapsed().as_secs_f64(),
            (cpu_seconds() - self.cpu).max(0.0),
        )
    }
}

#[cfg(test)]
mod clock_tests {
    use super::*;

    /// A thread that spins counts its CPU time as it goes: it reaches
    /// 0.1 s of its own CPU, never more than the wall time it took, and
    /// one that sleeps uses next to none; the process has used at least
    /// what the thread has (the other tests' threads run beside it, so the
    /// process's own time is only bounded below here). The spin runs
    /// until its CPU time is there (within 10 s of wall time), so that a
    /// loaded machine, which gives the thread less than a core, slows it
    /// without failing it.
    #[test]
    fn cpu_time_counts_work_and_not_sleep() {
        let thread = || cpu_seconds_of(libc::RUSAGE_THREAD);
        let (watch, before) = (Stopwatch::start(), thread());
        let mut x = 0u64;
        while thread() - before < 0.1 && watch.elapsed().0 < 10.0 {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        }
        let ((wall, process), spun) = (watch.elapsed(), thread() - before);
        assert!(
            spun >= 0.1 && spun < wall + 0.01,
            "{spun} s of CPU in {wall} s"
        );
        assert!(
            process >= spun - 0.01,
            "the process {process} s, its thread {spun} s"
        );
        let before = thread();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let slept = thread() - before;
        assert!(slept < 0.05, "{slept} s of CPU asleep");
    }
}
