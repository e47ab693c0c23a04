//! The operating system's floor for a lockstep graph: the same processes, on the same CPUs,
//! each spinning for a given step time and handing control on by yield-polling a counter in
//! shared memory, as the runtime's lockstep waits do, but with no bus, no samples and no node
//! code. What it takes per frame is what this machine's context switches and the graph's shape
//! cost on their own; the runtime cannot hand off faster than this with yield-polling waits.
//!
//! Each process is a forked child (its own address space, as the runtime's processes are). It
//! touches only memory mapped before the fork and calls no allocator, so forking a process with
//! threads is sound here.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// One step of a process: it waits for its inputs, spins for `work`, then marks its frame done.
#[derive(Debug, Clone)]
pub struct Stage {
    /// What it stands for (a node's name).
    pub name: String,
    /// The stages (indices into the model's stage list) whose frame it waits for, each with a
    /// lag in frames: 0 is the same frame, 1 the previous one (the sim waits for the commands of
    /// the frame it published last), 2 the one before (commands applied a frame late).
    pub inputs: Vec<(usize, u64)>,
    /// Its compute per frame.
    pub work: Duration,
}

/// One process: its stages in the order it runs them each frame, and the CPU it is pinned to
/// (`None`: unpinned).
#[derive(Debug, Clone)]
pub struct Process {
    /// Indices into the model's stage list.
    pub stages: Vec<usize>,
    /// The CPU, as a launch file's `cpus` gives it.
    pub cpu: Option<usize>,
}

/// A graph to hand frames through.
#[derive(Debug, Clone, Default)]
pub struct Model {
    /// Every stage; a process refers to its own by index.
    pub stages: Vec<Stage>,
    /// The processes.
    pub processes: Vec<Process>,
}

/// What a run of the model measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Frames every stage completed.
    pub frames: u64,
    /// Wall time from the start signal to the last stage's last frame.
    pub elapsed: Duration,
    /// Polls that found an input not ready (each one a `sched_yield`), per frame, over all
    /// processes.
    pub empty_polls_per_frame: f64,
}

impl Measured {
    /// Frames per second.
    pub fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-12)
    }

    /// Microseconds per frame.
    pub fn us_per_frame(&self) -> f64 {
        1e6 * self.elapsed.as_secs_f64() / self.frames.max(1) as f64
    }
}

/// Why a model could not run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModelError {
    /// A process or an input names a stage that does not exist, or a stage belongs to no process
    /// or to two.
    #[error("malformed hand-off model: {0}")]
    Malformed(String),
    /// The shared mapping or a fork failed.
    #[error("hand-off model: {0}")]
    Os(String),
    /// A child did not finish its frames.
    #[error("hand-off model: {0}")]
    Child(String),
}

/// One cache line per counter, so a stage's writes do not slow another's reads.
#[repr(C, align(64))]
struct Line(AtomicU64);

/// The shared page(s): one done-counter per stage, then per-process empty-poll counts and end
/// times, then the ready count and the start flag.
struct Shared {
    base: *mut Line,
    lines: usize,
}

impl Shared {
    fn map(lines: usize) -> Result<Shared, ModelError> {
        let len = lines * std::mem::size_of::<Line>();
        // SAFETY: an anonymous shared mapping with no address hint; checked for MAP_FAILED.
        let p = unsafe { libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED | libc::MAP_ANONYMOUS, -1, 0) };
        if p == libc::MAP_FAILED {
            return Err(ModelError::Os(format!("mmap: {}", std::io::Error::last_os_error())));
        }
        Ok(Shared { base: p.cast(), lines })
    }

    fn at(&self, i: usize) -> &AtomicU64 {
        assert!(i < self.lines);
        // SAFETY: `i` is in the mapping, which is zero-filled (a valid AtomicU64) and lives as
        // long as `self`.
        unsafe { &(*self.base.add(i)).0 }
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, unmapped once.
        unsafe { libc::munmap(self.base.cast(), self.lines * std::mem::size_of::<Line>()) };
    }
}

fn spin(work: Duration) {
    let end = Instant::now() + work;
    while Instant::now() < end {
        std::hint::spin_loop();
    }
}

impl Model {
    fn check(&self) -> Result<(), ModelError> {
        let mut owner = vec![None; self.stages.len()];
        for (p, process) in self.processes.iter().enumerate() {
            for &s in &process.stages {
                match owner.get_mut(s) {
                    None => return Err(ModelError::Malformed(format!("process {p} names stage {s}, of {}", self.stages.len()))),
                    Some(Some(q)) => return Err(ModelError::Malformed(format!("stage {s} ({}) is in processes {q} and {p}", self.stages[s].name))),
                    Some(o) => *o = Some(p),
                }
            }
        }
        if let Some(s) = owner.iter().position(Option::is_none) {
            return Err(ModelError::Malformed(format!("stage {s} ({}) is in no process", self.stages[s].name)));
        }
        for stage in &self.stages {
            if let Some(&(i, _)) = stage.inputs.iter().find(|(i, _)| *i >= self.stages.len()) {
                return Err(ModelError::Malformed(format!("stage {} waits for stage {i}, of {}", stage.name, self.stages.len())));
            }
        }
        Ok(())
    }

    /// Hands `frames` frames through the graph once and measures it.
    pub fn run(&self, frames: u64) -> Result<Measured, ModelError> {
        self.check()?;
        let (n, procs) = (self.stages.len(), self.processes.len());
        // Lines: stage counters, per-process polls, per-process end times, ready, start.
        let shared = Shared::map(n + 2 * procs + 2)?;
        let (polls_at, end_at, ready_at, start_at) = (n, n + procs, n + 2 * procs, n + 2 * procs + 1);
        let epoch = Instant::now();
        let mut children = Vec::new();
        for (p, process) in self.processes.iter().enumerate() {
            // SAFETY: the child runs only `child_loop` (atomics, the clock, sched_yield,
            // sched_setaffinity: no allocation, no locks) and leaves with `_exit`.
            let pid = unsafe { libc::fork() };
            if pid < 0 {
                let e = ModelError::Os(format!("fork: {}", std::io::Error::last_os_error()));
                reap(&children);
                return Err(e);
            }
            if pid == 0 {
                // A panic must not unwind into the parent's code that this child is a copy of.
                let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    if let Some(cpu) = process.cpu {
                        crate::pin_to(cpu);
                    }
                    shared.at(ready_at).fetch_add(1, Ordering::SeqCst);
                    while shared.at(start_at).load(Ordering::Acquire) == 0 {
                        // SAFETY: no preconditions.
                        unsafe { libc::sched_yield() };
                    }
                    let polls = self.child_loop(process, frames, &shared);
                    shared.at(polls_at + p).store(polls, Ordering::Relaxed);
                    shared.at(end_at + p).store(epoch.elapsed().as_nanos() as u64, Ordering::Release);
                }));
                // SAFETY: ends the child without running the parent's exit handlers.
                unsafe { libc::_exit(if ran.is_ok() { 0 } else { 1 }) };
            }
            children.push(pid);
        }
        while shared.at(ready_at).load(Ordering::Acquire) < procs as u64 {
            // A child that died before it was ready would leave this wait without an end.
            if children.iter().any(|&pid| exited(pid)) {
                for &pid in &children {
                    // SAFETY: signals our own child.
                    unsafe { libc::kill(pid, libc::SIGKILL) };
                }
                reap(&children);
                return Err(ModelError::Child("a process ended before the start".to_string()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let started = epoch.elapsed().as_nanos() as u64;
        shared.at(start_at).store(1, Ordering::Release);
        let failed = reap(&children);
        if failed > 0 {
            return Err(ModelError::Child(format!("{failed} of {procs} processes did not exit cleanly")));
        }
        if let Some(s) = (0..n).find(|&s| shared.at(s).load(Ordering::Acquire) != frames) {
            return Err(ModelError::Child(format!("stage {} completed {} of {frames} frames", self.stages[s].name, shared.at(s).load(Ordering::Acquire))));
        }
        let ended = (0..procs).map(|p| shared.at(end_at + p).load(Ordering::Acquire)).max().unwrap_or(started);
        let polls: u64 = (0..procs).map(|p| shared.at(polls_at + p).load(Ordering::Relaxed)).sum();
        Ok(Measured { frames, elapsed: Duration::from_nanos(ended.saturating_sub(started)), empty_polls_per_frame: polls as f64 / frames.max(1) as f64 })
    }

    /// A child's frames: for each frame, each of its stages waits for its inputs (yielding the
    /// CPU between polls), spins its work and marks the frame done. Returns its empty polls.
    fn child_loop(&self, process: &Process, frames: u64, shared: &Shared) -> u64 {
        let mut polls = 0;
        for frame in 1..=frames {
            for &s in &process.stages {
                let stage = &self.stages[s];
                for &(input, lag) in &stage.inputs {
                    let needed = frame.saturating_sub(lag);
                    while shared.at(input).load(Ordering::Acquire) < needed {
                        polls += 1;
                        // SAFETY: no preconditions.
                        unsafe { libc::sched_yield() };
                    }
                }
                spin(stage.work);
                shared.at(s).store(frame, Ordering::Release);
            }
        }
        polls
    }
}

/// True if child `pid` has ended (it is then reaped, and [`reap`] counts it as failed).
fn exited(pid: libc::pid_t) -> bool {
    let mut status = 0;
    // SAFETY: polls our own child without blocking; `status` is a valid out-pointer.
    unsafe { libc::waitpid(pid, &mut status, libc::WNOHANG) == pid }
}

/// Waits for every child; returns how many did not exit with status 0.
fn reap(children: &[libc::pid_t]) -> usize {
    children
        .iter()
        .filter(|&&pid| {
            let mut status = 0;
            // SAFETY: waits for our own child; `status` is a valid out-pointer.
            let r = unsafe { libc::waitpid(pid, &mut status, 0) };
            r != pid || !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage(name: &str, inputs: Vec<(usize, u64)>, us: u64) -> Stage {
        Stage { name: name.into(), inputs, work: Duration::from_micros(us) }
    }

    /// A ring of three processes on one CPU: every frame passes through each in turn, so a
    /// frame takes at least the three steps' work, and every stage completes every frame.
    #[test]
    fn a_chain_completes_every_frame_and_takes_at_least_its_work() {
        let model = Model {
            stages: vec![stage("a", vec![(2, 1)], 20), stage("b", vec![(0, 0)], 20), stage("c", vec![(1, 0)], 20)],
            processes: (0..3).map(|s| Process { stages: vec![s], cpu: None }).collect(),
        };
        let m = model.run(200).unwrap();
        assert_eq!(m.frames, 200);
        assert!(m.us_per_frame() >= 60.0, "a frame passes through 3 x 20 us of work in sequence: {} us", m.us_per_frame());
    }

    #[test]
    fn a_stage_in_no_process_or_an_unknown_input_is_refused() {
        let orphan = Model { stages: vec![stage("a", vec![], 1), stage("b", vec![], 1)], processes: vec![Process { stages: vec![0], cpu: None }] };
        assert!(matches!(orphan.run(1), Err(ModelError::Malformed(m)) if m.contains("stage 1 (b) is in no process")));
        let unknown = Model { stages: vec![stage("a", vec![(5, 0)], 1)], processes: vec![Process { stages: vec![0], cpu: None }] };
        assert!(matches!(unknown.run(1), Err(ModelError::Malformed(m)) if m.contains("waits for stage 5")));
        let twice = Model { stages: vec![stage("a", vec![], 1)], processes: vec![Process { stages: vec![0], cpu: None }, Process { stages: vec![0], cpu: None }] };
        assert!(matches!(twice.run(1), Err(ModelError::Malformed(m)) if m.contains("in processes 0 and 1")));
    }
}
