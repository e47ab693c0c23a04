//! Where and how eagerly a launched process runs: `cpus = [..]` (its CPU affinity) and
//! `nice = N` (its scheduling niceness) in its launch-file entry, both set between fork and exec.
//!
//! On two cores, a process that reads camera frames another core has just drawn pays for
//! moving every drawn cache line across; pinning each robot's render and perception to one core
//! keeps those lines local. CPUs this machine (or the launcher's own affinity) lacks are dropped,
//! so one launch file runs anywhere.

use std::os::unix::process::CommandExt;
use std::process::Command;

/// The largest CPU number a launch file may name (the kernel's `CPU_SETSIZE`).
pub const MAX_CPU: usize = libc::CPU_SETSIZE as usize - 1;

/// The CPUs the launcher itself may run on (every online CPU unless it was started pinned).
pub fn allowed() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity writes at most its size.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0 {
        return Vec::new();
    }
    (0..=MAX_CPU).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
}

/// `requested` split into the CPUs the launcher may use and the ones it may not.
pub fn usable(requested: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let allowed = allowed();
    requested.iter().partition(|c| allowed.contains(c))
}

/// Pins the child `cmd` starts to `cpus`, between fork and exec (nothing when `cpus` is empty).
pub fn pin(cmd: &mut Command, cpus: &[usize]) {
    if cpus.is_empty() {
        return;
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET only writes bits below MAX_CPU.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.iter().filter(|&&c| c <= MAX_CPU) {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: sched_setaffinity is async-signal-safe; the set was built before the fork.
    unsafe {
        cmd.pre_exec(move || {
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// The niceness a launch file may give (the kernel's range).
pub const NICE_RANGE: std::ops::RangeInclusive<i32> = -20..=19;

/// Gives the child `cmd` starts the niceness `nice`, between fork and exec (nothing for 0). A
/// niceness below the launcher's needs privileges: the start then fails with the OS error.
pub fn nice(cmd: &mut Command, nice: i32) {
    if nice == 0 {
        return;
    }
    // SAFETY: setpriority is async-signal-safe. PRIO_PROCESS with 0 is the calling thread,
    // the child's only thread before exec; threads it starts later inherit the value.
    unsafe {
        cmd.pre_exec(move || {
            if libc::setpriority(libc::PRIO_PROCESS, 0, nice) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The child really runs pinned: its kernel status lists only the CPU asked for.
    #[test]
    fn a_pinned_child_runs_on_the_cpus_asked_for() {
        let first = *allowed().first().expect("the launcher may run somewhere");
        let mut cmd = Command::new("grep");
        cmd.args(["Cpus_allowed_list", "/proc/self/status"]);
        pin(&mut cmd, &[first]);
        let out = cmd.output().expect("run grep");
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(text.split(':').nth(1).map(str::trim), Some(first.to_string().as_str()), "{text}");
        let mut unpinned = Command::new("grep");
        unpinned.args(["Cpus_allowed_list", "/proc/self/status"]);
        pin(&mut unpinned, &[]);
        let text = String::from_utf8_lossy(&unpinned.output().expect("run grep").stdout).to_string();
        let all = allowed();
        if all.len() > 1 {
            assert_ne!(text.split(':').nth(1).map(str::trim), Some(first.to_string().as_str()), "no cpus: not pinned ({text})");
        }
    }

    /// The child really runs at the niceness asked for: field 19 of its `/proc/self/stat`.
    #[test]
    fn a_niced_child_runs_at_the_niceness_asked_for() {
        let niceness = |n: i32| {
            let mut cmd = Command::new("cat");
            cmd.arg("/proc/self/stat");
            nice(&mut cmd, n);
            let out = String::from_utf8(cmd.output().expect("run cat").stdout).unwrap();
            // The fields after the command name in parentheses; niceness is field 19 overall.
            out.rsplit(')').next().unwrap().split_whitespace().nth(16).unwrap().parse::<i32>().unwrap()
        };
        let own = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
        assert_eq!(niceness(0), own);
        assert_eq!(niceness(19), 19);
        if own <= 7 {
            assert_eq!(niceness(7), 7);
        }
    }

    #[test]
    fn cpus_the_launcher_may_not_use_are_dropped() {
        let all = allowed();
        let (kept, dropped) = usable(&[all[0], MAX_CPU]);
        assert_eq!(kept, vec![all[0]]);
        assert_eq!(dropped, if all.contains(&MAX_CPU) { vec![] } else { vec![MAX_CPU] });
    }
}
