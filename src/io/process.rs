//! Whether a process is alive, and when it started (which tells it from a
//! later process given the same PID): what decides whether a lock or a
//! leftover belongs to a run that is gone.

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
