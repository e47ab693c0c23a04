//! The launcher's terminal: the processes' lines and the launcher's own messages, printed so that
//! they never overwrite the progress bar (it is hidden while a line is printed, then redrawn) and
//! never interleave.

use std::io::Write;
use std::sync::Mutex;

use indicatif::ProgressBar;

/// The progress bar on the terminal, if one is shown.
static BAR: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Shows `bar` under the printed lines until [`detach_bar`].
pub fn attach_bar(bar: &ProgressBar) {
    if let Ok(mut b) = BAR.lock() {
        *b = Some(bar.clone());
    }
}

/// Stops keeping lines clear of the bar.
pub fn detach_bar() {
    if let Ok(mut b) = BAR.lock() {
        *b = None;
    }
}

fn print(write: impl FnOnce()) {
    // The lock also keeps lines of different threads from interleaving.
    let guard = BAR.lock();
    match guard.as_ref().ok().and_then(|b| b.as_ref()) {
        Some(bar) => bar.suspend(write),
        None => write(),
    }
}

/// Prints one line on stdout.
pub fn line(text: &str) {
    print(|| {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    });
}

/// Prints one line on stderr (the launcher's own messages).
pub fn eline(text: &str) {
    print(|| {
        let mut err = std::io::stderr().lock();
        let _ = writeln!(err, "{text}");
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A terminal that records what is done to it.
    #[derive(Debug, Clone, Default)]
    struct Recorder(Arc<Mutex<Vec<String>>>);

    impl Recorder {
        fn push(&self, op: String) {
            self.0.lock().unwrap().push(op);
        }
    }

    impl indicatif::TermLike for Recorder {
        fn width(&self) -> u16 {
            80
        }
        fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
            self.push(format!("up {n}"));
            Ok(())
        }
        fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
            self.push(format!("down {n}"));
            Ok(())
        }
        fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.push(format!("line {s}"));
            Ok(())
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.push(format!("str {s}"));
            Ok(())
        }
        fn clear_line(&self) -> std::io::Result<()> {
            self.push("clear".into());
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_line_is_printed_with_the_bar_cleared_and_drawn_again_after_it() {
        let term = Recorder::default();
        let bar = ProgressBar::with_draw_target(Some(10), indicatif::ProgressDrawTarget::term_like(Box::new(term.clone())));
        bar.set_position(3);
        bar.tick();
        attach_bar(&bar);
        print(|| term.push("TEXT".into()));
        detach_bar();
        let ops = term.0.lock().unwrap().clone();
        let at = ops.iter().position(|o| o == "TEXT").unwrap();
        assert!(ops[..at].iter().rev().take_while(|o| !o.starts_with("str") && !o.starts_with("line")).any(|o| o == "clear"), "the bar is cleared first: {ops:?}");
        assert!(ops[at + 1..].iter().any(|o| o.starts_with("str") || o.starts_with("line")), "and drawn again after: {ops:?}");
        // Without a bar attached nothing is drawn around a line.
        let before = term.0.lock().unwrap().len();
        print(|| term.push("PLAIN".into()));
        assert_eq!(term.0.lock().unwrap().len(), before + 1);
    }
}
