//! Writing animation frames as PNGs on background threads, off the frame loop's critical path.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use rayon::prelude::*;

use crate::Error;
use crate::output::Image;

/// One frame queued for a [`PngWriter`] thread: where, the sRGB bytes, width, height.
type PngJob = (PathBuf, Vec<u8>, u32, u32);

/// Writes PNG frames on background threads, off the frame loop's critical path: the caller
/// converts each image to sRGB bytes (in parallel) and queues it; `threads` workers encode and
/// write. The queue is bounded (`queue` frames), so a loop that renders faster than the disk
/// and encoders keep up waits in [`submit`](Self::submit) — that wait is part of the frame's
/// `write_ms`, so the measured frame rate is one the writers sustain. Every file is written
/// to a temporary name in its folder and renamed, as [`crate::output::write_image`] does.
#[derive(Debug)]
pub struct PngWriter {
    tx: Option<SyncSender<PngJob>>,
    workers: Vec<JoinHandle<()>>,
    error: Arc<Mutex<Option<Error>>>,
    inputs: Vec<PathBuf>,
}

impl PngWriter {
    /// `threads` encoder threads (at least 1) behind a queue of `queue` frames (at least 1).
    /// `inputs`: the scene's files, which no frame may replace.
    pub fn new(threads: usize, queue: usize, inputs: Vec<PathBuf>) -> Self {
        let (tx, rx) = sync_channel::<PngJob>(queue.max(1));
        let rx = Arc::new(Mutex::new(rx));
        let error = Arc::new(Mutex::new(None));
        let workers = (0..threads.max(1))
            .map(|k| {
                let (rx, error) = (Arc::clone(&rx), Arc::clone(&error));
                std::thread::Builder::new()
                    .name(format!("raypack png {k}"))
                    .spawn(move || png_worker(&rx, &error))
            })
            .filter_map(|w| match w {
                Ok(w) => Some(w),
                Err(e) => {
                    log::warn!("cannot start a PNG writer thread: {e}");
                    None
                }
            })
            .collect();
        Self {
            tx: Some(tx),
            workers,
            error,
            inputs,
        }
    }

    /// Converts `image` to sRGB bytes and queues it for `path` (waits while the queue is
    /// full). Returns the first error a writer thread met, if any, so that a failing disk
    /// stops the loop.
    pub fn submit(&self, image: &Image, path: PathBuf) -> Result<(), Error> {
        self.take_error()?;
        crate::output::check_not_input(&path, &self.inputs)?;
        let rgb: Vec<u8> = image
            .color
            .par_iter()
            .flat_map_iter(|c| c.map(crate::output::linear_to_srgb8))
            .collect();
        let job = (path, rgb, image.width, image.height);
        let sent = match (&self.tx, self.workers.is_empty()) {
            (Some(tx), false) => tx.send(job).map_err(|e| e.0),
            _ => Err(job),
        };
        if let Err((path, rgb, w, h)) = sent {
            // No writer thread: write here.
            write_png_bytes(&path, &rgb, w, h)?;
        }
        Ok(())
    }

    /// Waits until every queued frame is written; the first error any writer met.
    pub fn finish(mut self) -> Result<(), Error> {
        self.tx = None;
        for w in self.workers.drain(..) {
            if w.join().is_err() {
                return Err(Error::Output {
                    path: PathBuf::from("(PNG writer thread)"),
                    reason: "a PNG writer thread panicked".into(),
                });
            }
        }
        self.take_error()
    }

    fn take_error(&self) -> Result<(), Error> {
        let mut e = self
            .error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        e.take().map_or(Ok(()), Err)
    }
}

impl Drop for PngWriter {
    fn drop(&mut self) {
        self.tx = None;
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

fn png_worker(rx: &Mutex<Receiver<PngJob>>, error: &Mutex<Option<Error>>) {
    loop {
        let job = {
            let rx = rx.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            rx.recv()
        };
        let Ok((path, rgb, w, h)) = job else { return };
        if let Err(e) = write_png_bytes(&path, &rgb, w, h) {
            let mut slot = error
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            slot.get_or_insert(e);
        }
    }
}

/// Encodes sRGB bytes as a PNG at `path` (via a temporary file in the same folder, renamed).
fn write_png_bytes(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<(), Error> {
    crate::output::write_rgb8_png_atomically(path, rgb, w, h).map_err(|reason| Error::Output {
        path: path.to_owned(),
        reason,
    })
}
