//! Progress: a bar on a terminal (indicatif), plain log lines elsewhere (tracing).

use super::*;

/// Progress of a run: a bar on a terminal, log lines otherwise.
pub(super) struct Progress {
    pub(super) bar: Option<indicatif::ProgressBar>,
    pub(super) total: u64,
    pub(super) done: std::sync::atomic::AtomicU64,
    pub(super) start: std::time::Instant,
}

impl Progress {
    pub(super) fn new(frames: u64) -> Progress {
        use std::io::IsTerminal;
        let bar = (frames > 1 && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(frames);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames, {per_sec}, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            total: frames,
            done: Default::default(),
            start: std::time::Instant::now(),
        }
    }

    pub(super) fn frame_done(&self, file: &Path, note: Option<String>) {
        let note = note.unwrap_or_default();
        match &self.bar {
            Some(b) => {
                b.set_message(format!("{} {note}", file.display()));
                b.inc(1);
            }
            None => {
                let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                let left = self.total.saturating_sub(done);
                let eta = self.start.elapsed().as_secs_f64() / done as f64 * left as f64;
                tracing::info!(
                    file = %file.display(),
                    frames = format!("{done}/{}", self.total),
                    eta_s = format!("{eta:.1}"),
                    "frame rendered {note}",
                );
            }
        }
    }

    pub(super) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
