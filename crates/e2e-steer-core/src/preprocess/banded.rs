//! Decoding only the restart-marker band around the crop
//! ([`crate::camera::restart`]), optionally split in two
//! (`preprocess.jpeg_threads: 2`): a [`BandWorker`] decodes the lower half
//! of the band while the caller decodes the upper half.
//!
//! Pixels are exactly those of the ordinary decode (tests below and in
//! `pipeline.rs`): each half is cut one MCU row beyond the seam, so chroma
//! upsampling has its neighbours for every row that is kept. Buffers are
//! allocated once: the lower half's [`BandJob`] goes to the worker and
//! comes back.
//!
//! The core starts no thread and reads no clock. The adapter that builds
//! the pre-processor supplies the worker (the live node's `e2e-jpeg-band`
//! thread, `e2e_steer::workers`); without one, [`InlineWorker`] decodes the
//! lower half on the caller's thread after the upper one (same pixels).

use crate::camera::jpeg::{scaled, DecodeRegion};
use crate::camera::restart::{Band, RestartBands};
use crate::camera::{FrameError, JpegHeader, TurboDecoder};

/// The lower half of a band: the band's own JPEG, the rows to decode, the
/// decoder and the output buffer. [`BandJob::run`] is all a worker calls.
#[derive(Debug)]
pub struct BandJob {
    jpeg: Vec<u8>,
    out: Vec<u8>,
    band: Band,
    rows: DecodeRegion,
    turbo: TurboDecoder,
    result: Option<Result<(), FrameError>>,
}

impl BandJob {
    fn new(out_len: usize) -> Result<Self, FrameError> {
        Ok(Self {
            jpeg: Vec::with_capacity(out_len / 6),
            out: vec![0; out_len],
            band: Band {
                first_row: 0,
                rows: 0,
            },
            rows: DecodeRegion {
                x: 0,
                y: 0,
                width: 0,
                height: 0,
            },
            turbo: TurboDecoder::new()?,
            result: None,
        })
    }

    /// Decodes the job's rows (on whatever thread the worker runs it).
    pub fn run(&mut self) {
        let r = decode_part(
            &mut self.turbo,
            &self.jpeg,
            self.band,
            self.rows,
            1,
            &mut self.out,
        );
        self.result = Some(r);
    }
}

/// Runs [`BandJob`]s away from the caller (see the module documentation).
pub trait BandWorker: Send + std::fmt::Debug {
    /// Starts `job` ([`BandJob::run`]); a worker that cannot take it hands
    /// it back.
    fn start(&mut self, job: Box<BandJob>) -> Result<(), Box<BandJob>>;
    /// Waits for the job started last and returns it; `None` if the worker
    /// is gone (the job with it).
    fn finish(&mut self) -> Option<Box<BandJob>>;
}

/// Runs the job on the caller's thread when it is finished.
#[derive(Debug, Default)]
pub struct InlineWorker {
    job: Option<Box<BandJob>>,
}

impl BandWorker for InlineWorker {
    fn start(&mut self, job: Box<BandJob>) -> Result<(), Box<BandJob>> {
        self.job = Some(job);
        Ok(())
    }

    fn finish(&mut self) -> Option<Box<BandJob>> {
        let mut job = self.job.take()?;
        job.run();
        Some(job)
    }
}

/// The worker and its idle job (`None` while it is out).
#[derive(Debug)]
struct Split {
    worker: Box<dyn BandWorker>,
    job: Option<Box<BandJob>>,
}

/// The decode of one restart band: `out` receives rows of `region.width * 3`
/// bytes for `region` (in frame coordinates at 1/`denom` scale).
#[derive(Debug)]
pub(super) struct BandedJpeg {
    jpeg: Vec<u8>,
    split: Option<Split>,
    last: Option<Band>,
}

impl BandedJpeg {
    /// With a `worker`, bands are split in two.
    pub fn new(
        frame_width: usize,
        frame_height: usize,
        worker: Option<Box<dyn BandWorker>>,
    ) -> Result<Self, FrameError> {
        let split = match worker {
            Some(worker) => Some(Split {
                worker,
                job: Some(Box::new(BandJob::new(frame_width * frame_height * 3)?)),
            }),
            None => None,
        };
        Ok(Self {
            jpeg: Vec::with_capacity(frame_width * frame_height / 2),
            split,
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
        let split = self.split.as_mut().filter(|s| s.job.is_some());
        let result = match (seam, split) {
            (Some(seam), Some(split)) => {
                let upper = bands.band(top, seam + bands.mcu_height);
                let lower = bands.band(seam - bands.mcu_height, bottom);
                split.start(&bands, data, lower, region, bottom)?;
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
                let theirs = split.finish(out, region, seam);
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

impl Split {
    /// Hands the worker rows `band.first_row..bottom` of the lower band.
    /// `None` (the frame is decoded whole) when the band does not assemble.
    fn start(
        &mut self,
        bands: &RestartBands,
        data: &[u8],
        band: Band,
        region: DecodeRegion,
        bottom: usize,
    ) -> Option<()> {
        let mut job = self.job.take()?;
        if bands.assemble(data, band, &mut job.jpeg).is_none() {
            self.job = Some(job);
            return None;
        }
        job.band = band;
        job.rows = DecodeRegion {
            y: band.first_row,
            height: bottom.min(band.first_row + band.rows) - band.first_row,
            ..region
        };
        job.result = None;
        if let Err(job) = self.worker.start(job) {
            self.job = Some(job);
            return None;
        }
        Some(())
    }

    /// Waits for the worker and copies its rows from `seam` on into `out`
    /// (which holds `region`'s rows).
    fn finish(
        &mut self,
        out: &mut [u8],
        region: DecodeRegion,
        seam: usize,
    ) -> Result<(), FrameError> {
        let lost = || FrameError::Unsupported {
            format: "jpeg",
            what: "the band decode worker stopped".into(),
        };
        let mut job = self.worker.finish().ok_or_else(lost)?;
        let copied = match job.result.take() {
            Some(Ok(())) => {
                let pitch = region.width * 3;
                let from = (seam - job.rows.y) * pitch;
                let to = (seam - region.y) * pitch;
                let len = (region.y + region.height - seam) * pitch;
                match (job.out.get(from..from + len), out.get_mut(to..to + len)) {
                    (Some(src), Some(dst)) => {
                        dst.copy_from_slice(src);
                        Ok(())
                    }
                    _ => Err(lost()),
                }
            }
            Some(Err(e)) => Err(e),
            None => Err(lost()),
        };
        self.job = Some(job);
        copied
    }
}
