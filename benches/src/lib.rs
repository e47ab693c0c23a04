//! Shared helpers of the benchmarks: percentiles, process CPU time, the raw iceoryx2 ports
//! the bus is compared against, and the machine's floors (idle wake-up, [`handoff`]).

pub mod handoff;

use std::time::Duration;

/// The median of `values` (the upper one of an even count), as the benches compare alternating
/// rounds. Panics on no values.
pub fn median(values: &[f64]) -> f64 {
    assert!(!values.is_empty(), "no values");
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The setting `name` from the environment, `default` when unset; an unreadable value stops the
/// bench with a message naming the variable (a typo must not run the defaults silently).
pub fn env_or(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("{name}={v:?}: expected a whole number")),
        Err(_) => default,
    }
}

/// The comma-separated list `name` from the environment (`default` when unset), items trimmed,
/// empty ones dropped.
pub fn env_list(name: &str, default: &str) -> Vec<String> {
    std::env::var(name).unwrap_or_else(|_| default.into()).split(',').map(str::trim).filter(|i| !i.is_empty()).map(String::from).collect()
}

/// The mean of `values` and the half-width of its 95 % Student-t interval (`None` for fewer than
/// two values): what a paired comparison's ratios say once the host's drift between runs is
/// larger than the effect measured. Panics on no values.
pub fn mean_interval(values: &[f64]) -> (f64, Option<f64>) {
    assert!(!values.is_empty(), "no values");
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, None);
    }
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, Some(t95(n - 1) * (variance / n as f64).sqrt()))
}

/// The two-sided 95 % quantile of Student's t with `df` degrees of freedom (`df` >= 1).
fn t95(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052,
        2.048, 2.045, 2.042,
    ];
    TABLE.get(df.max(1) - 1).copied().unwrap_or(1.96)
}

/// p50 / p99 / max of a set of durations in nanoseconds.
#[derive(Debug, Clone, Copy)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Percentiles {
    /// Computes the percentiles (sorts `samples`).
    pub fn of(samples: &mut [u64]) -> Percentiles {
        assert!(!samples.is_empty(), "no samples");
        samples.sort_unstable();
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize] as f64;
        Percentiles { p50: at(0.5), p99: at(0.99), max: *samples.last().unwrap() as f64 }
    }

    /// The median of each figure over rounds (alternating rounds, compared in one run).
    pub fn median_of(rounds: &[Percentiles]) -> Percentiles {
        assert!(!rounds.is_empty(), "no rounds");
        let of = |f: fn(&Percentiles) -> f64| median(&rounds.iter().map(f).collect::<Vec<_>>());
        Percentiles { p50: of(|p| p.p50), p99: of(|p| p.p99), max: of(|p| p.max) }
    }

    /// `p50 / p99 / max` in microseconds.
    pub fn us(&self) -> String {
        format!("p50 {:8.1} us  p99 {:8.1} us  max {:8.1} us", self.p50 / 1e3, self.p99 / 1e3, self.max / 1e3)
    }
}

/// The machine's floor for a realtime frame's wake-ups: one thread pinned to each CPU this
/// process may use sleeps to the same absolute `period` boundaries (`clock_nanosleep`,
/// `TIMER_ABSTIME`, on `CLOCK_MONOTONIC`) for `ticks` periods with nothing else to do, as a
/// realtime run's processes sleep between frames, and measures how late each wake-up is. On a
/// VM an idle vCPU halts, and its wake-up waits for the host to run it again; no process on that
/// core can start its part of a frame sooner. Returns each CPU's lateness percentiles, in CPU
/// order.
pub fn idle_wakeup_floor(period: Duration, ticks: u32) -> Vec<(usize, Percentiles)> {
    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
    let first = rivals_contract::monotonic_ns() + period_ns;
    let threads: Vec<_> = rivals::affinity::allowed()
        .into_iter()
        .map(|cpu| {
            std::thread::spawn(move || {
                pin_to(cpu);
                let mut late = Vec::with_capacity(ticks as usize);
                for k in 0..u64::from(ticks.max(1)) {
                    let at = first + k * period_ns;
                    let ts = libc::timespec { tv_sec: (at / 1_000_000_000) as libc::time_t, tv_nsec: (at % 1_000_000_000) as libc::c_long };
                    // SAFETY: clock_nanosleep reads `ts` and writes nothing with a null remainder.
                    while unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) } == libc::EINTR {}
                    late.push(rivals_contract::monotonic_ns().saturating_sub(at));
                }
                (cpu, Percentiles::of(&mut late))
            })
        })
        .collect();
    threads.into_iter().map(|t| t.join().expect("wake-up floor thread")).collect()
}

/// Pins the calling thread to `cpu`, one of [`rivals::affinity::allowed`] (the launcher's
/// `affinity::pin` pins a child between fork and exec, not a running thread).
pub(crate) fn pin_to(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes one bit below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// The machine's CPU time so far, from the `cpu` line of `/proc/stat`: (stolen, all), in
/// clock ticks. Steal is the time the hypervisor ran something else while this VM's CPUs
/// wanted to run; on this machine kind it swings from 0 to a third within an hour.
pub fn cpu_ticks() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let ticks: Vec<u64> = line.split_whitespace().skip(1).map(|v| v.parse().ok()).collect::<Option<_>>()?;
    // user nice system idle iowait irq softirq steal (guest time is counted in user already).
    let all = ticks.iter().take(8).sum();
    Some((*ticks.get(7)?, all))
}

/// Measures the host's steal over a stretch of a benchmark.
#[derive(Debug, Clone, Copy)]
pub struct Steal(Option<(u64, u64)>);

impl Steal {
    /// Starts measuring.
    pub fn start() -> Steal {
        Steal(cpu_ticks())
    }

    /// The share of the machine's CPU time stolen since [`Steal::start`], in percent (`None`
    /// where `/proc/stat` cannot be read or no tick passed).
    pub fn percent(self) -> Option<f64> {
        let ((s0, a0), (s1, a1)) = (self.0?, cpu_ticks()?);
        (a1 > a0).then(|| 100.0 * (s1.saturating_sub(s0)) as f64 / (a1 - a0) as f64)
    }

    /// `host steal N %` for a figure's line (`host steal unknown` without `/proc/stat`).
    pub fn label(self) -> String {
        self.percent().map_or("host steal unknown".to_string(), |p| format!("host steal {p:.0} %"))
    }
}

/// User + system CPU time of a process, from `/proc/<pid>/stat`.
pub fn cpu_time(pid: u32) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // Fields after the command: state is index 0, utime 11, stime 12 (stat(5) fields 14 and 15).
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as u64;
    Some(Duration::from_nanos((utime + stime) * 1_000_000_000 / ticks.max(1)))
}

/// The path of a helper binary next to the benchmark's own executable.
pub fn helper(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let mut dir = exe.parent().expect("dir").to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir.join(name)
}

/// `rivals launch FILE --quiet` of a run of its own under `runs`, with each of `sets` as a
/// `--set`: the command (not started) and the run's id (its directory is `runs/<id>`). Stops
/// the bench if the release binaries were not built.
pub fn launch_command(runs: &std::path::Path, file: &str, sets: &[impl AsRef<str>]) -> (std::process::Command, String) {
    let rivals = helper("rivals");
    assert!(rivals.exists(), "{} is missing: run `cargo build --release` first", rivals.display());
    let id = rivals_bus::RunContext::unique("bench").run_id().to_string();
    let mut cmd = std::process::Command::new(&rivals);
    cmd.args(["launch", file, "--quiet", "--run-id", &id, "--runs-dir"]).arg(runs);
    for s in sets {
        cmd.args(["--set", s.as_ref()]);
    }
    (cmd, id)
}

/// The last line of `runs/<id>/logs/<process>.log` that contains `has` (empty if none).
pub fn log_line(run_dir: &std::path::Path, process: &str, has: &str) -> String {
    std::fs::read_to_string(run_dir.join("logs").join(format!("{process}.log"))).ok().and_then(|t| t.lines().rev().find(|l| l.contains(has)).map(str::to_string)).unwrap_or_default()
}

/// The sim's frames per second from its summary line (`... (41234 frames/s)`), if it has one.
pub fn frames_per_s(sim_line: &str) -> Option<f64> {
    sim_line.split(" frames/s)").next()?.rsplit('(').next()?.trim().parse().ok()
}

/// Plain iceoryx2 ports for the raw baseline, opened without the bus (both ends of the raw
/// ping-pong use these, so they open the services identically).
pub mod raw {
    use iceoryx2::prelude::*;
    use iceoryx2::service::port_factory::{event, publish_subscribe};
    use rivals_bus::Wire;
    use rivals_contract::Header;
    use rivals_tests::fixtures::Tick;

    /// A node isolated in the run's prefix and root path.
    pub fn node(ctx: &rivals_bus::RunContext) -> Node<ipc::Service> {
        NodeBuilder::new().config(&ctx.iceoryx_config()).create::<ipc::Service>().expect("raw node")
    }

    /// The `Tick` publish-subscribe service `name`.
    pub fn pubsub(node: &Node<ipc::Service>, name: &str) -> publish_subscribe::PortFactory<ipc::Service, Wire<Tick>, Wire<Header>> {
        node.service_builder(&ServiceName::new(name).expect("service name")).publish_subscribe::<Wire<Tick>>().user_header::<Wire<Header>>().open_or_create().expect("raw pubsub service")
    }

    /// Publishes `tick` on `publisher`, its header stamped with the publish time.
    pub fn send(publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, Wire<Tick>, Wire<Header>>, tick: Tick) {
        let mut s = publisher.loan_uninit().expect("raw loan");
        *s.user_header_mut() = Wire(Header { publish_ns: rivals_contract::monotonic_ns(), ..Header::default() });
        s.write_payload(Wire(tick)).send().expect("raw send");
    }

    /// The event service `name`.
    pub fn event(node: &Node<ipc::Service>, name: &str) -> event::PortFactory<ipc::Service> {
        node.service_builder(&ServiceName::new(name).expect("service name")).event().open_or_create().expect("raw event service")
    }
}

#[cfg(test)]
mod tests {
    use super::{Steal, cpu_ticks, frames_per_s, mean_interval};

    #[test]
    fn the_frame_rate_is_read_from_the_sims_summary_line() {
        let line = "sim: 1500 trials, 208959 frames in 5.18 s (40328 frames/s); passer 610 interceptor 376 draw 514";
        assert_eq!(frames_per_s(line), Some(40328.0));
        assert_eq!(frames_per_s("sim: stopped"), None);
        assert_eq!(frames_per_s(""), None);
    }

    #[test]
    fn the_interval_of_a_mean_is_students_and_narrows_with_more_values() {
        // 1, 2, 3: mean 2, standard error 1 / sqrt(3), t(2) = 4.303.
        let (mean, half) = mean_interval(&[1.0, 2.0, 3.0]);
        assert!((mean - 2.0).abs() < 1e-12);
        assert!((half.unwrap() - 4.303 / 3f64.sqrt()).abs() < 1e-9, "{half:?}");
        let (_, wider) = mean_interval(&[1.0, 3.0]);
        assert!(wider.unwrap() > half.unwrap());
        assert_eq!(mean_interval(&[5.0]), (5.0, None));
        // Past the table the normal quantile.
        let many: Vec<f64> = (0..100).map(|i| f64::from(i % 2)).collect();
        let (m, h) = mean_interval(&many);
        assert!((m - 0.5).abs() < 1e-12 && (h.unwrap() - 1.96 * (0.25f64 * 100.0 / 99.0).sqrt() / 10.0).abs() < 1e-9);
    }

    #[test]
    fn steal_is_a_share_of_the_cpu_time_that_passed() {
        let steal = Steal::start();
        let (stolen, all) = cpu_ticks().expect("/proc/stat has a cpu line");
        assert!(stolen <= all);
        // Wait (working) until the machine's CPU time has moved on by a tick.
        while cpu_ticks().unwrap().1 == all {
            std::hint::black_box(all);
        }
        let p = steal.percent().expect("a tick passed");
        assert!((0.0..=100.0).contains(&p), "{p}");
        assert!(steal.label().starts_with("host steal "), "{}", steal.label());
    }
}
