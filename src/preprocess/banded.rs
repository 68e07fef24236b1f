//! Decoding only the restart-marker band around the crop
//! ([`crate::camera::restart`]), optionally split between this thread and
//! one helper thread (`preprocess.jpeg_threads: 2`): the helper decodes the
//! lower half of the band while the caller decodes the upper half.
//!
//! Pixels are exactly those of the ordinary decode (tests below and in
//! `pipeline.rs`): each half is cut one MCU row beyond the seam, so chroma
//! upsampling has its neighbours for every row that is kept. Buffers are
//! allocated once; the helper is handed work through a mutex and condvar.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use crate::camera::jpeg::{scaled, DecodeRegion};
use crate::camera::restart::{Band, RestartBands};
use crate::camera::{FrameError, JpegHeader, TurboDecoder};

/// The decode of one restart band: `out` receives rows of `region.width * 3`
/// bytes for `region` (in frame coordinates at 1/`denom` scale).
#[derive(Debug)]
pub(super) struct BandedJpeg {
    jpeg: Vec<u8>,
    helper: Option<Helper>,
    last: Option<Band>,
}

impl BandedJpeg {
    /// `threads`: 1 (decode here) or 2 (with a helper thread).
    pub fn new(
        frame_width: usize,
        frame_height: usize,
        threads: usize,
    ) -> Result<Self, FrameError> {
        let helper = if threads > 1 {
            Some(Helper::spawn(frame_width * frame_height * 3)?)
        } else {
            None
        };
        Ok(Self {
            jpeg: Vec::with_capacity(frame_width * frame_height / 2),
            helper,
            last: None,
        })
    }

    /// The band the last frame was decoded from.
    pub fn last_band(&self) -> Option<Band> {
        self.last
    }

    /// Decodes the crop `x0..x1`, `y0..y1` (at 1/`denom` scale, with the
    /// margin of [`TurboDecoder::region_covering`]) of `data` through
    /// restart bands into `out`, and returns the region `out` holds. `None`
    /// when the file has no usable restart markers (or they are damaged):
    /// the caller then decodes the file itself, which reports any damage.
    pub fn decode(
        &mut self,
        turbo: &mut TurboDecoder,
        data: &[u8],
        frame: (usize, usize),
        denom: usize,
        (x0, x1, y0, y1): (usize, usize, usize, usize),
        out: &mut [u8],
    ) -> Option<Result<DecodeRegion, FrameError>> {
        self.last = None;
        let bands = RestartBands::parse(data)?;
        if (bands.width, bands.height) != frame {
            return None;
        }
        let header = JpegHeader {
            width: bands.width,
            height: bands.height,
            mcu_width: bands.mcu_width,
        };
        let region = TurboDecoder::region_covering(&header, denom, x0, x1, y0, y1);
        let (top, bottom) = (region.y * denom, (region.y + region.height) * denom);
        let band = bands.band(top, bottom);
        if band.rows == bands.height {
            return None;
        }
        let seam = seam(&bands, denom, top, bottom);
        let result = match (seam, self.helper.as_ref()) {
            (Some(seam), Some(helper)) => {
                let upper = bands.band(top, seam + bands.mcu_height);
                let lower = bands.band(seam - bands.mcu_height, bottom);
                helper.start(&bands, data, lower, region, bottom)?;
                let mine = match bands.assemble(data, upper, &mut self.jpeg) {
                    Some(()) => {
                        let rows = DecodeRegion {
                            height: (upper.first_row + upper.rows).min(bottom) - top,
                            ..region
                        };
                        decode_part(turbo, &self.jpeg, upper, rows, 1, out)
                    }
                    None => Err(FrameError::Corrupt {
                        format: "jpeg",
                        reason: "restart markers out of sequence".into(),
                    }),
                };
                let theirs = helper.finish(out, region, seam);
                self.last = Some(Band {
                    first_row: upper.first_row,
                    rows: lower.first_row + lower.rows - upper.first_row,
                });
                mine.and(theirs).map(|()| region)
            }
            _ => {
                bands.assemble(data, band, &mut self.jpeg)?;
                self.last = Some(band);
                let rows = DecodeRegion {
                    height: region
                        .height
                        .min(scaled(band.first_row + band.rows, denom) - region.y),
                    ..region
                };
                decode_part(turbo, &self.jpeg, band, rows, denom, out).map(|()| rows)
            }
        };
        Some(result)
    }
}

/// Where to split `top..bottom` between the two threads: a restart row
/// boundary near the middle with at least two MCU rows on either side, at
/// full scale only.
fn seam(bands: &RestartBands, denom: usize, top: usize, bottom: usize) -> Option<usize> {
    if denom != 1 {
        return None;
    }
    let unit = bands.mcu_height * bands.row_step();
    let seam = (top + bottom) / 2 / unit * unit;
    let margin = 2 * bands.mcu_height;
    (seam >= top + margin && seam + margin <= bottom).then_some(seam)
}

/// Decodes `rows` (frame coordinates at 1/`denom` scale) of the band JPEG
/// `jpeg` (which starts at full-scale row `band.first_row`) into `out`.
fn decode_part(
    turbo: &mut TurboDecoder,
    jpeg: &[u8],
    band: Band,
    rows: DecodeRegion,
    denom: usize,
    out: &mut [u8],
) -> Result<(), FrameError> {
    let local = DecodeRegion {
        y: rows.y - band.first_row / denom,
        ..rows
    };
    turbo.decode_rgb(jpeg, denom, Some(local), out).map(|_| ())
}

/// How long [`Helper::finish`] spins before it sleeps.
const SPIN_LIMIT: std::time::Duration = std::time::Duration::from_millis(5);

/// The job, its condvar, and "the helper is decoding" (what the caller spins
/// on; the helper holds the mutex while it decodes).
type Shared = (Mutex<Job>, Condvar, AtomicBool);

/// The helper thread and the job it shares with the caller.
#[derive(Debug)]
struct Helper {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

#[derive(Debug)]
struct Job {
    jpeg: Vec<u8>,
    out: Vec<u8>,
    band: Band,
    rows: DecodeRegion,
    state: JobState,
}

#[derive(Debug)]
enum JobState {
    Idle,
    Pending,
    Done(Result<(), FrameError>),
    Stop,
}

impl Helper {
    fn spawn(out_len: usize) -> Result<Self, FrameError> {
        let empty = DecodeRegion {
            x: 0,
            y: 0,
            width: 0,
            height: 0,
        };
        let job = Job {
            jpeg: Vec::with_capacity(out_len / 6),
            out: vec![0; out_len],
            band: Band {
                first_row: 0,
                rows: 0,
            },
            rows: empty,
            state: JobState::Idle,
        };
        let shared = Arc::new((Mutex::new(job), Condvar::new(), AtomicBool::new(false)));
        let mut turbo = TurboDecoder::new()?;
        let theirs = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("e2e-jpeg-band".into())
            .spawn(move || helper_loop(&theirs, &mut turbo))
            .map_err(|e| FrameError::Unsupported {
                format: "jpeg",
                what: format!("cannot start the band decode thread: {e}"),
            })?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Hands the helper rows `band.first_row..bottom` of the lower band.
    fn start(
        &self,
        bands: &RestartBands,
        data: &[u8],
        band: Band,
        region: DecodeRegion,
        bottom: usize,
    ) -> Option<()> {
        let (lock, cv, busy) = &*self.shared;
        let mut job = lock.lock().ok()?;
        bands.assemble(data, band, &mut job.jpeg)?;
        job.band = band;
        job.rows = DecodeRegion {
            y: band.first_row,
            height: bottom.min(band.first_row + band.rows) - band.first_row,
            ..region
        };
        job.state = JobState::Pending;
        busy.store(true, Ordering::Release);
        cv.notify_one();
        Some(())
    }

    /// Waits for the helper and copies its rows from `seam` on into `out`
    /// (which holds `region`'s rows).
    fn finish(&self, out: &mut [u8], region: DecodeRegion, seam: usize) -> Result<(), FrameError> {
        let lost = || FrameError::Unsupported {
            format: "jpeg",
            what: "the band decode thread stopped".into(),
        };
        let (lock, cv, busy) = &*self.shared;
        // Spin first (the halves take about as long): a thread that sleeps
        // here is woken on the helper's core by the scheduler, and the model
        // then runs with cold caches (+0.8 ms measured). Sleep after 5 ms.
        let spin_from = std::time::Instant::now();
        while busy.load(Ordering::Acquire) && spin_from.elapsed() < SPIN_LIMIT {
            std::hint::spin_loop();
        }
        let mut job = lock.lock().map_err(|_| lost())?;
        while matches!(job.state, JobState::Pending) {
            job = cv.wait(job).map_err(|_| lost())?;
        }
        match std::mem::replace(&mut job.state, JobState::Idle) {
            JobState::Done(Ok(())) => {}
            JobState::Done(Err(e)) => return Err(e),
            _ => return Err(lost()),
        }
        let pitch = region.width * 3;
        let from = (seam - job.rows.y) * pitch;
        let to = (seam - region.y) * pitch;
        let len = (region.y + region.height - seam) * pitch;
        let src = job.out.get(from..from + len).ok_or_else(lost)?;
        out.get_mut(to..to + len)
            .ok_or_else(lost)?
            .copy_from_slice(src);
        Ok(())
    }
}

fn helper_loop(shared: &Shared, turbo: &mut TurboDecoder) {
    let (lock, cv, busy) = shared;
    let Ok(mut job) = lock.lock() else { return };
    loop {
        match job.state {
            JobState::Stop => return,
            JobState::Pending => {
                let j = &mut *job;
                let result = decode_part(turbo, &j.jpeg, j.band, j.rows, 1, &mut j.out);
                j.state = JobState::Done(result);
                busy.store(false, Ordering::Release);
                cv.notify_all();
            }
            JobState::Idle | JobState::Done(_) => {}
        }
        job = match cv.wait(job) {
            Ok(j) => j,
            Err(_) => return,
        };
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        let (lock, cv, _) = &*self.shared;
        if let Ok(mut job) = lock.lock() {
            job.state = JobState::Stop;
        }
        cv.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
