//! Progress reporting shared by the tasks: an indicatif bar on a terminal, plain lines
//! otherwise (CI logs, pipes).

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// A progress reporter over `len` steps.
pub struct Progress {
    bar: Option<ProgressBar>,
    len: u64,
    label: String,
}

impl Progress {
    /// Starts reporting `len` steps of the work called `label`.
    pub fn new(label: &str, len: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(len);
            let style =
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} (eta {eta})")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(label.to_string());
            bar
        });
        Progress {
            bar,
            len,
            label: label.to_string(),
        }
    }

    /// Marks step `pos` (1-based) done, with a short message.
    pub fn step(&self, pos: u64, msg: &str) {
        match &self.bar {
            Some(bar) => {
                bar.set_position(pos);
                bar.set_message(msg.to_string());
            }
            None => eprintln!("{} {pos}/{}: {msg}", self.label, self.len),
        }
    }

    /// Ends the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
