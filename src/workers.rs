//! Threads the core asks for but never starts itself.
//!
//! [`BandThread`] is the `e2e-jpeg-band` thread of `preprocess.jpeg_threads:
//! 2`: it runs the core's [`BandJob`]s (the lower half of a JPEG's restart
//! band) while the inference thread decodes the upper half. The job's
//! buffers travel to the thread and back, so nothing is allocated per
//! frame. [`preprocessor`] builds the pre-processor every adapter (the live
//! node, replay, `infer`, the benches) uses, with this thread when the
//! parameters ask for two.

use e2e_steer_core::camera::FrameError;
use e2e_steer_core::preprocess::{
    BandJob, BandWorker, PreprocessInitError, PreprocessParams, Preprocessor,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long [`BandThread::finish`] spins before it sleeps.
const SPIN_LIMIT: Duration = Duration::from_millis(5);

/// The pre-processor of `params`, with a [`BandThread`] when
/// `jpeg_threads` is 2.
pub fn preprocessor(params: &PreprocessParams) -> Result<Preprocessor, PreprocessInitError> {
    if params.jpeg_threads > 1 {
        let thread = BandThread::spawn().map_err(PreprocessInitError::Decoder)?;
        Preprocessor::with_band_worker(params, Box::new(thread))
    } else {
        Preprocessor::new(params)
    }
}

#[derive(Debug)]
enum State {
    Idle,
    Pending(Box<BandJob>),
    Done(Box<BandJob>),
    Stop,
}

/// The job slot, its condvar, and "the thread is decoding" (what the
/// caller spins on; the thread holds the mutex while it decodes).
type Shared = (Mutex<State>, Condvar, AtomicBool);

/// The band decode thread.
#[derive(Debug)]
pub struct BandThread {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl BandThread {
    pub fn spawn() -> Result<Self, FrameError> {
        let shared = Arc::new((
            Mutex::new(State::Idle),
            Condvar::new(),
            AtomicBool::new(false),
        ));
        let theirs = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("e2e-jpeg-band".into())
            .spawn(move || run(&theirs))
            .map_err(|e| FrameError::Unsupported {
                format: "jpeg",
                what: format!("cannot start the band decode thread: {e}"),
            })?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }
}

impl BandWorker for BandThread {
    fn start(&mut self, job: Box<BandJob>) -> Result<(), Box<BandJob>> {
        let (lock, cv, busy) = &*self.shared;
        let Ok(mut state) = lock.lock() else {
            return Err(job);
        };
        *state = State::Pending(job);
        busy.store(true, Ordering::Release);
        cv.notify_one();
        Ok(())
    }

    fn finish(&mut self) -> Option<Box<BandJob>> {
        let (lock, cv, busy) = &*self.shared;
        // Spin first (the halves take about as long): a thread that sleeps
        // here is woken on the helper's core by the scheduler, and the model
        // then runs with cold caches (+0.8 ms measured). Sleep after 5 ms.
        let spin_from = Instant::now();
        while busy.load(Ordering::Acquire) && spin_from.elapsed() < SPIN_LIMIT {
            std::hint::spin_loop();
        }
        let mut state = lock.lock().ok()?;
        while matches!(*state, State::Pending(_)) {
            state = cv.wait(state).ok()?;
        }
        match std::mem::replace(&mut *state, State::Idle) {
            State::Done(job) => Some(job),
            other => {
                *state = other;
                None
            }
        }
    }
}

fn run(shared: &Shared) {
    let (lock, cv, busy) = shared;
    let Ok(mut state) = lock.lock() else { return };
    loop {
        match std::mem::replace(&mut *state, State::Idle) {
            State::Stop => return,
            State::Pending(mut job) => {
                job.run();
                *state = State::Done(job);
                busy.store(false, Ordering::Release);
                cv.notify_all();
            }
            other => *state = other,
        }
        state = match cv.wait(state) {
            Ok(s) => s,
            Err(_) => return,
        };
    }
}

impl Drop for BandThread {
    fn drop(&mut self) {
        let (lock, cv, _) = &*self.shared;
        if let Ok(mut state) = lock.lock() {
            *state = State::Stop;
        }
        cv.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The thread gives the same pixels as the inline worker, on a frame
    /// with restart markers, frame after frame.
    #[test]
    fn the_band_thread_decodes_what_the_core_decodes_inline() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let plain = std::fs::read(root.join("tests/data/frames/straight.jpg")).unwrap();
        let jpeg = e2e_steer_core::camera::restart::with_restart_rows(&plain, 1).unwrap();
        let params = PreprocessParams {
            jpeg_decoder: e2e_steer_core::camera::JpegDecoderKind::TurbojpegCrop,
            jpeg_threads: 2,
            ..PreprocessParams::default()
        };
        let mut inline = Preprocessor::new(&params).unwrap();
        let mut threaded = preprocessor(&params).unwrap();
        for _ in 0..3 {
            let want = inline.process_jpeg(&jpeg).unwrap().to_vec();
            let got = threaded.process_jpeg(&jpeg).unwrap();
            assert!(got == want.as_slice());
            assert!(threaded.last_restart_band().is_some());
        }
    }
}
