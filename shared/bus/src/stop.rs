//! SIGINT / SIGTERM as a stop request. iceoryx2 catches both, but it installs its handlers at a
//! process's first blocking wait, and it reports a caught signal to one wait only. Until that
//! first wait a SIGTERM kills the process with nothing cleaned up, and a process that finds
//! data queued at every wait never blocks (seen: a test follower that got its first sample
//! before it ever waited died of the launcher's SIGTERM, while it should have ignored it).
//! [`catch_stop_signals`] installs the handlers at once, and the request is latched here, so
//! every later wait reports it.

use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::signal::SignalHandler;

/// Set once a stop signal was seen by any wait of this process.
static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs iceoryx2's SIGINT / SIGTERM handlers now (the node runner does this before it
/// starts a node; a process that joins a bus without the runner calls it itself). From then
/// on a stop signal does not kill the process: its next wait returns [`crate::Wake::Stop`].
pub fn catch_stop_signals() {
    stop_requested();
}

/// True once SIGINT or SIGTERM arrived (asks iceoryx2's handler, which reports a signal once,
/// and remembers the answer).
pub fn stop_requested() -> bool {
    if REQUESTED.load(Ordering::Relaxed) {
        return true;
    }
    let requested = SignalHandler::termination_requested();
    if requested {
        note_stop_request();
    }
    requested
}

/// True if a stop request was already seen (no call into iceoryx2: for the fast paths).
pub(crate) fn stop_seen() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// Remembers a stop request a wait reported.
pub(crate) fn note_stop_request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use std::process::Command;
    use std::time::Duration;

    /// This test binary running only the test `name`, with `env` set so that the test takes its
    /// child's part (the signal latch is process-wide, so each such test needs a process).
    fn in_a_child(name: &str, env: &str) -> Command {
        let mut cmd = Command::new(std::env::current_exe().unwrap());
        cmd.args(["--exact", name, "--nocapture", "--test-threads", "1"]).env(env, "1");
        cmd
    }

    const CHILD: &str = "RIVALS_STOP_SIGNAL_CHILD";
    const NAME: &str = "stop::tests::a_sigterm_before_any_wait_is_caught_and_every_later_wait_reports_it";

    /// Runs in a child process (the latch is process-wide): without the handlers installed
    /// up front the SIGTERM it sends itself would kill it.
    #[test]
    fn a_sigterm_before_any_wait_is_caught_and_every_later_wait_reports_it() {
        if std::env::var_os(CHILD).is_some() {
            super::catch_stop_signals();
            // SAFETY: raise(3) on this process.
            unsafe { libc::raise(libc::SIGTERM) };
            let ws = crate::waitset().unwrap();
            let waiter = crate::Waiter::new(&ws, &[]).unwrap();
            let wakes: Vec<crate::Wake> = (0..2).map(|_| waiter.wait(Duration::from_secs(5)).unwrap()).collect();
            println!("alive after SIGTERM; waits: {wakes:?}; requested: {}", super::stop_requested());
            return;
        }
        let out = in_a_child(NAME, CHILD).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "the child died: {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("alive after SIGTERM; waits: [Stop, Stop]; requested: true"), "{stdout}");
    }

    const PAUSED_CHILD: &str = "RIVALS_PAUSED_WAIT_CHILD";
    const PAUSED_NAME: &str = "stop::tests::a_wait_stopped_and_continued_goes_on_waiting";

    /// SIGSTOP then SIGCONT (Ctrl-Z and `fg`, a debugger) ends a blocking wait with EINTR, which
    /// iceoryx2 reports as an interrupt: the wait goes on to its timeout, it is not a stop.
    #[test]
    fn a_wait_stopped_and_continued_goes_on_waiting() {
        use std::io::BufRead;
        if std::env::var_os(PAUSED_CHILD).is_some() {
            super::catch_stop_signals();
            let run = crate::RunGuard(crate::RunContext::unique("paused"));
            let ws = crate::waitset().unwrap();
            let bus = crate::Bus::join(&run.0, "paused").unwrap();
            let sub = bus.subscriber(&rivals_contract::topics::LOG_ACK).unwrap();
            let waiter = crate::Waiter::new(&ws, &[&sub]).unwrap();
            println!("waiting");
            let wake = waiter.wait(Duration::from_secs(3)).unwrap();
            println!("wake: {wake:?}; requested: {}", super::stop_requested());
            return;
        }
        let mut child = in_a_child(PAUSED_NAME, PAUSED_CHILD).stdout(std::process::Stdio::piped()).spawn().unwrap();
        let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
        assert!(lines.by_ref().map_while(Result::ok).any(|l| l.contains("waiting")), "the child never waited");
        let pid = child.id() as libc::pid_t;
        let state = || std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().and_then(|s| s.rsplit(')').next().and_then(|r| r.split_whitespace().next()).map(str::to_string));
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        let start = std::time::Instant::now();
        while state().as_deref() != Some("T") {
            assert!(start.elapsed() < Duration::from_secs(10), "the child did not stop: {:?}", state());
            std::thread::yield_now();
        }
        // SAFETY: as above.
        unsafe { libc::kill(pid, libc::SIGCONT) };
        let rest: Vec<String> = lines.map_while(Result::ok).collect();
        let status = child.wait().unwrap();
        assert!(status.success(), "the child died: {status:?}\n{rest:?}");
        assert!(rest.iter().any(|l| l.contains("wake: Timeout; requested: false")), "{rest:?}");
    }
}
