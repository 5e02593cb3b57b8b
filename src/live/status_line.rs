//! The one-line live status on stderr: redrawn in place on a terminal
//! (`indicatif`, cut to the terminal's width, so it never wraps and never
//! scrolls), one plain line per update otherwise (logs, `journalctl`).
//! Callers update it about once per second.

use std::io::{IsTerminal, Write};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Where the status goes.
pub enum StatusLine {
    /// A terminal: one line redrawn in place.
    Tty(ProgressBar),
    /// Anything else: a line per update.
    Plain(Box<dyn Write + Send>),
}

impl StatusLine {
    /// On stderr, redrawn in place when it is a terminal.
    pub fn stderr() -> StatusLine {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{wide_msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            StatusLine::Tty(bar)
        } else {
            StatusLine::Plain(Box::new(std::io::stderr()))
        }
    }

    /// Show `line` (replacing the previous one on a terminal).
    pub fn show(&mut self, line: &str) {
        match self {
            StatusLine::Tty(bar) => bar.set_message(line.to_string()),
            StatusLine::Plain(w) => {
                // A status line that cannot be written is not worth stopping for.
                let _ = writeln!(w, "{line}");
            }
        }
    }

    /// Leave the last line on screen and move past it.
    pub fn finish(&mut self) {
        match self {
            StatusLine::Tty(bar) => bar.finish(),
            StatusLine::Plain(w) => {
                let _ = w.flush();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn plain_output_is_one_line_per_update_without_control_characters() {
        let buf = Shared::default();
        let mut s = StatusLine::Plain(Box::new(buf.clone()));
        s.show("navigating imu 200");
        s.show("navigating imu 400");
        s.finish();
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        assert_eq!(text, "navigating imu 200\nnavigating imu 400\n");
    }

    #[test]
    fn a_hidden_terminal_bar_takes_updates() {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
        let mut s = StatusLine::Tty(bar.clone());
        s.show("aligning");
        assert_eq!(bar.message(), "aligning");
        s.finish();
        assert!(bar.is_finished());
    }
}
