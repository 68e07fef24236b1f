//! Restart-marker bands: decoding only the rows of a JPEG that the crop
//! needs.
//!
//! A sequential JPEG's Huffman data cannot be entered in the middle, so a
//! crop decode still entropy-decodes every row above the crop (rows 0..496
//! of the reference crop: about 40 % of the decode time). When the encoder
//! wrote restart markers (`DRI` + `RSTn`), each restart interval starts with
//! fresh DC predictions and is byte-aligned, so the rows from one restart
//! boundary on can be decoded on their own. [`RestartBands::assemble`] builds
//! that part as a JPEG of its own: the original headers with the frame
//! height replaced, the entropy data of the band's intervals with their
//! `RSTn` renumbered from `RST0` (libjpeg checks the sequence), and `EOI`.
//!
//! Only baseline / extended sequential Huffman JPEGs with one interleaved
//! scan qualify; anything else ([`RestartBands::parse`] gives `None`) takes
//! the ordinary crop decode, which also reports corrupt data. The output
//! buffer is reused, so steady state allocates nothing.

use memchr::memchr;

/// Where the parts of a JPEG with restart markers are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartBands {
    /// Offset of the 2-byte frame height in the SOF segment.
    sof_height_at: usize,
    /// Offset of the first entropy-coded byte (just after the SOS segment).
    scan_at: usize,
    pub width: usize,
    pub height: usize,
    /// MCU size in pixels.
    pub mcu_width: usize,
    pub mcu_height: usize,
    /// MCUs per restart interval (DRI).
    pub restart_interval: usize,
}

/// A run of MCU rows starting and ending on restart boundaries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Band {
    /// First pixel row of the band in the frame.
    pub first_row: usize,
    /// Rows in the band (the assembled JPEG's height).
    pub rows: usize,
}

fn be16(data: &[u8], at: usize) -> Option<usize> {
    Some(usize::from(u16::from_be_bytes([
        *data.get(at)?,
        *data.get(at + 1)?,
    ])))
}

/// Greatest common divisor (for the restart alignment in rows).
fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

impl RestartBands {
    /// Reads the headers up to SOS. `None` when the file has no restart
    /// markers or is not a single-scan sequential Huffman JPEG (or its
    /// headers are malformed: the ordinary decode then reports that).
    pub fn parse(data: &[u8]) -> Option<Self> {
        if data.get(..2)? != [0xFF, 0xD8] {
            return None;
        }
        let mut at = 2;
        let mut sof: Option<(usize, usize, usize, usize, usize, usize)> = None;
        let mut restart_interval = 0;
        loop {
            if *data.get(at)? != 0xFF {
                return None;
            }
            let marker = *data.get(at + 1)?;
            if marker == 0xFF {
                at += 1; // fill byte
                continue;
            }
            let len = be16(data, at + 2)?;
            if len < 2 {
                return None;
            }
            let seg = data.get(at + 4..at + 2 + len)?;
            match marker {
                // Baseline and extended sequential, Huffman.
                0xC0 | 0xC1 => {
                    let height = be16(seg, 1)?;
                    let width = be16(seg, 3)?;
                    let nf = usize::from(*seg.get(5)?);
                    let (mut hmax, mut vmax) = (1, 1);
                    for c in 0..nf {
                        let hv = *seg.get(6 + 3 * c + 1)?;
                        hmax = hmax.max(usize::from(hv >> 4));
                        vmax = vmax.max(usize::from(hv & 0x0F));
                    }
                    if nf == 1 {
                        (hmax, vmax) = (1, 1); // non-interleaved: 8x8 MCUs
                    }
                    if height == 0 || width == 0 || nf == 0 || hmax > 4 || vmax > 4 {
                        return None;
                    }
                    sof = Some((at + 5, width, height, nf, 8 * hmax, 8 * vmax));
                }
                // Progressive, lossless, arithmetic-coded: not handled.
                0xC2 | 0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF => return None,
                0xDD => restart_interval = be16(seg, 0)?,
                0xDA => {
                    let (sof_height_at, width, height, nf, mcu_width, mcu_height) = sof?;
                    let ns = usize::from(*seg.first()?);
                    if ns != nf || restart_interval == 0 {
                        return None;
                    }
                    return Some(Self {
                        sof_height_at,
                        scan_at: at + 2 + len,
                        width,
                        height,
                        mcu_width,
                        mcu_height,
                        restart_interval,
                    });
                }
                0xD8 | 0xD9 | 0xD0..=0xD7 | 0x01 => return None,
                _ => {}
            }
            at += 2 + len;
        }
    }

    fn mcus_per_row(&self) -> usize {
        self.width.div_ceil(self.mcu_width)
    }

    fn mcu_rows(&self) -> usize {
        self.height.div_ceil(self.mcu_height)
    }

    /// MCU rows between restart boundaries that start a row:
    /// lcm(interval, MCUs per row) / MCUs per row.
    pub fn row_step(&self) -> usize {
        let per_row = self.mcus_per_row();
        self.restart_interval / gcd(self.restart_interval, per_row)
    }

    /// The smallest band of whole restart intervals, starting and ending at
    /// the start of an MCU row (or at the image's end), that holds pixel rows
    /// `rows.start..rows.end`.
    pub fn band(&self, first_row: usize, end_row: usize) -> Band {
        let step = self.row_step();
        let end_row = end_row.min(self.height);
        let r0 = first_row.min(end_row) / self.mcu_height / step * step;
        let r1 = end_row
            .div_ceil(self.mcu_height)
            .div_ceil(step)
            .saturating_mul(step)
            .min(self.mcu_rows());
        let first = r0 * self.mcu_height;
        Band {
            first_row: first,
            rows: (r1 * self.mcu_height).min(self.height) - first,
        }
    }

    /// Writes `band` of `data` (the file this was parsed from) into `out` as
    /// a JPEG of its own. `None` if the entropy data does not hold the
    /// expected restart markers in sequence (corrupt or truncated file).
    pub fn assemble(&self, data: &[u8], band: Band, out: &mut Vec<u8>) -> Option<()> {
        let ri = self.restart_interval;
        let per_row = self.mcus_per_row();
        let total_intervals = (per_row * self.mcu_rows()).div_ceil(ri);
        let r0 = band.first_row / self.mcu_height;
        let r1 = (band.first_row + band.rows).div_ceil(self.mcu_height);
        // Intervals k0..k1 make the band; interval k starts after the k-th
        // RST marker (counting from 1) and ends at the (k+1)-th.
        let k0 = r0 * per_row / ri;
        let k1 = (r1 * per_row).div_ceil(ri).min(total_intervals);
        let (mut start, mut end) = (None, None);
        if k0 == 0 {
            start = Some(self.scan_at);
        }
        let mut seen = 0; // RST markers passed
        let mut at = self.scan_at;
        while start.is_none() || end.is_none() {
            let ff = at + memchr(0xFF, data.get(at..)?)?;
            let mut next = ff + 1;
            while *data.get(next)? == 0xFF {
                next += 1;
            }
            let m = *data.get(next)?;
            match m {
                0x00 => {}
                0xD0..=0xD7 => {
                    if usize::from(m - 0xD0) != seen % 8 {
                        return None;
                    }
                    seen += 1;
                    if seen == k1 {
                        end = Some(ff);
                    }
                    if seen == k0 {
                        start = Some(next + 1);
                    }
                }
                // EOI (or any other marker) ends the scan.
                _ => {
                    if start.is_none() || k1 != total_intervals {
                        return None;
                    }
                    end = Some(ff);
                }
            }
            at = next + 1;
        }
        let (start, end) = (start?, end?);
        out.clear();
        out.extend_from_slice(data.get(..self.sof_height_at)?);
        out.extend_from_slice(&u16::try_from(band.rows).ok()?.to_be_bytes());
        out.extend_from_slice(data.get(self.sof_height_at + 2..self.scan_at)?);
        let scan_from = out.len();
        out.extend_from_slice(data.get(start..end)?);
        // Renumber the band's RST markers from RST0.
        let (mut i, mut n) = (scan_from, 0u8);
        while let Some(off) = memchr(0xFF, &out[i..]) {
            let j = i + off + 1;
            match out.get(j) {
                Some(0xD0..=0xD7) => {
                    out[j] = 0xD0 + n % 8;
                    n = n.wrapping_add(1);
                }
                Some(_) => {}
                None => break,
            }
            i = j;
        }
        out.extend_from_slice(&[0xFF, 0xD9]);
        Some(())
    }
}

/// Rewrites `jpeg` with a restart marker every `rows` MCU rows, losslessly
/// (libjpeg-turbo's `tj3Transform`, as `jpegtran -restart N`: the DCT
/// coefficients, and so the decoded pixels, are unchanged). For tests,
/// benches and for checking what a camera with restart markers would gain;
/// not used on the frame path.
pub fn with_restart_rows(jpeg: &[u8], rows: u16) -> Result<Vec<u8>, crate::camera::FrameError> {
    use turbojpeg::raw;
    let fail = |what: &str| crate::camera::FrameError::Corrupt {
        format: "jpeg",
        reason: format!("adding restart markers: {what}"),
    };
    // SAFETY: a fresh transformer handle, destroyed before returning; the
    // header is read before tj3Transform (as the API requires); libjpeg-turbo
    // allocates the output (freed with tj3Free after copying it).
    unsafe {
        let tj = raw::tj3Init(raw::TJINIT_TJINIT_TRANSFORM as libc::c_int);
        if tj.is_null() {
            return Err(fail("no transformer"));
        }
        let mut out: *mut u8 = std::ptr::null_mut();
        let mut size: raw::size_t = 0;
        let xform = raw::tjtransform {
            r: raw::tjregion {
                x: 0,
                y: 0,
                w: 0,
                h: 0,
            },
            op: raw::TJXOP_TJXOP_NONE as libc::c_int,
            options: 0,
            data: std::ptr::null_mut(),
            customFilter: None,
        };
        let ok = raw::tj3Set(
            tj,
            raw::TJPARAM_TJPARAM_RESTARTROWS as libc::c_int,
            libc::c_int::from(rows),
        ) == 0
            && raw::tj3DecompressHeader(tj, jpeg.as_ptr(), jpeg.len() as raw::size_t) == 0
            && raw::tj3Transform(
                tj,
                jpeg.as_ptr(),
                jpeg.len() as raw::size_t,
                1,
                &mut out,
                &mut size,
                &xform,
            ) == 0;
        let result = if ok && !out.is_null() {
            Ok(std::slice::from_raw_parts(out, size as usize).to_vec())
        } else {
            let msg = std::ffi::CStr::from_ptr(raw::tj3GetErrorStr(tj));
            Err(fail(&msg.to_string_lossy()))
        };
        raw::tj3Free(out.cast());
        raw::tj3Destroy(tj);
        result
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camera::jpeg::{DecodeRegion, TurboDecoder};

    /// A test pattern JPEG (4:2:0 or grayscale) with a restart marker every
    /// `restart_blocks` MCUs (0: none).
    pub(crate) fn jpeg_with_restarts(
        w: usize,
        h: usize,
        gray: bool,
        restart_blocks: i32,
    ) -> Vec<u8> {
        let mut px = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let p = (y * w + x) * 3;
                px[p] = ((x * 7 + y * 3) % 256) as u8;
                px[p + 1] = ((x * x / 7 + y) % 256) as u8;
                px[p + 2] = ((x ^ y) % 256) as u8;
            }
        }
        encode_with_restarts(&px, w, h, gray, restart_blocks)
    }

    /// RGB8 `px` encoded by libjpeg-turbo at quality 90 with a restart
    /// marker every `restart_blocks` MCUs.
    pub(crate) fn encode_with_restarts(
        px: &[u8],
        w: usize,
        h: usize,
        gray: bool,
        restart_blocks: i32,
    ) -> Vec<u8> {
        use turbojpeg::raw;
        assert_eq!(px.len(), w * h * 3);
        // SAFETY: a fresh compressor; tj3Compress8 allocates `buf`
        // (freed with tj3Free); `px` holds h rows of w * 3 bytes.
        unsafe {
            let tj = raw::tj3Init(raw::TJINIT_TJINIT_COMPRESS as libc::c_int);
            assert!(!tj.is_null());
            let samp = if gray {
                raw::TJSAMP_TJSAMP_GRAY
            } else {
                raw::TJSAMP_TJSAMP_420
            };
            raw::tj3Set(
                tj,
                raw::TJPARAM_TJPARAM_SUBSAMP as libc::c_int,
                samp as libc::c_int,
            );
            raw::tj3Set(tj, raw::TJPARAM_TJPARAM_QUALITY as libc::c_int, 90);
            raw::tj3Set(
                tj,
                raw::TJPARAM_TJPARAM_RESTARTBLOCKS as libc::c_int,
                restart_blocks,
            );
            let mut buf: *mut u8 = std::ptr::null_mut();
            let mut size: raw::size_t = 0;
            let rc = raw::tj3Compress8(
                tj,
                px.as_ptr(),
                w as libc::c_int,
                (w * 3) as libc::c_int,
                h as libc::c_int,
                raw::TJPF_TJPF_RGB as libc::c_int,
                &mut buf,
                &mut size,
            );
            assert_eq!(rc, 0);
            let out = std::slice::from_raw_parts(buf, size as usize).to_vec();
            raw::tj3Free(buf.cast());
            raw::tj3Destroy(tj);
            out
        }
    }

    fn full_decode(jpeg: &[u8], w: usize, h: usize) -> Vec<u8> {
        let mut out = vec![0u8; w * h * 3];
        TurboDecoder::new()
            .unwrap()
            .decode_rgb(jpeg, 1, None, &mut out)
            .unwrap();
        out
    }

    /// Every band decodes to the same pixels as the full image has there,
    /// apart from the band's outermost MCU row next to a cut (chroma
    /// upsampling lacks its neighbour there), for several restart
    /// intervals, including ones that do not divide a row.
    #[test]
    fn bands_decode_like_the_full_image() {
        let (w, h) = (200, 150); // 13 x 10 MCUs of 16x16 (last ones partial)
        for ri in [13, 26, 5, 1, 130] {
            let jpeg = jpeg_with_restarts(w, h, false, ri);
            let bands = RestartBands::parse(&jpeg).expect("restart markers");
            assert_eq!((bands.width, bands.height, bands.mcu_height), (w, h, 16));
            assert_eq!(bands.restart_interval, ri as usize);
            let full = full_decode(&jpeg, w, h);
            let mut sub = Vec::new();
            for (a, b) in [(40, 90), (0, 30), (100, 150), (17, 149), (64, 65)] {
                let band = bands.band(a, b);
                assert!(band.first_row <= a && band.first_row + band.rows >= b);
                assert_eq!(band.first_row % (16 * bands.row_step()), 0);
                bands.assemble(&jpeg, band, &mut sub).expect("assemble");
                let mut px = vec![0u8; w * band.rows * 3];
                TurboDecoder::new()
                    .unwrap()
                    .decode_rgb(&sub, 1, None, &mut px)
                    .unwrap_or_else(|e| panic!("ri {ri} band {band:?}: {e}"));
                let top = if band.first_row == 0 { 0 } else { 16 };
                let bottom = if band.first_row + band.rows == h {
                    0
                } else {
                    16
                };
                for y in top..band.rows.saturating_sub(bottom) {
                    let row = (band.first_row + y) * w * 3;
                    assert_eq!(
                        px[y * w * 3..(y + 1) * w * 3],
                        full[row..row + w * 3],
                        "ri {ri} band {band:?} row {}",
                        band.first_row + y
                    );
                }
            }
        }
    }

    #[test]
    fn restart_markers_are_added_losslessly() {
        let (w, h) = (200, 150);
        let plain = jpeg_with_restarts(w, h, false, 0);
        assert_eq!(RestartBands::parse(&plain), None);
        let marked = with_restart_rows(&plain, 2).unwrap();
        let bands = RestartBands::parse(&marked).unwrap();
        assert_eq!((bands.restart_interval, bands.row_step()), (26, 2));
        assert_eq!(full_decode(&marked, w, h), full_decode(&plain, w, h));
        assert!(with_restart_rows(b"garbage", 1).is_err());
    }

    #[test]
    fn grayscale_uses_8x8_mcus() {
        let jpeg = jpeg_with_restarts(64, 48, true, 8);
        let bands = RestartBands::parse(&jpeg).unwrap();
        assert_eq!(
            (bands.mcu_width, bands.mcu_height, bands.row_step()),
            (8, 8, 1)
        );
        let full = full_decode(&jpeg, 64, 48);
        let band = bands.band(16, 32);
        assert_eq!(
            band,
            Band {
                first_row: 16,
                rows: 16
            }
        );
        let mut sub = Vec::new();
        bands.assemble(&jpeg, band, &mut sub).unwrap();
        let mut px = vec![0u8; 64 * 16 * 3];
        let mut dec = TurboDecoder::new().unwrap();
        let r = dec.decode_rgb(&sub, 1, None, &mut px).unwrap();
        assert_eq!(
            r,
            DecodeRegion {
                x: 0,
                y: 0,
                width: 64,
                height: 16
            }
        );
        // Grayscale has no upsampling: every row is exact.
        assert_eq!(px, full[16 * 64 * 3..32 * 64 * 3]);
    }

    #[test]
    fn files_without_restarts_or_damaged_ones_are_not_banded() {
        assert_eq!(
            RestartBands::parse(&jpeg_with_restarts(64, 48, false, 0)),
            None
        );
        assert_eq!(RestartBands::parse(b"not a jpeg"), None);
        assert_eq!(RestartBands::parse(&[]), None);
        let jpeg = jpeg_with_restarts(200, 150, false, 13);
        // Cut in the headers: no layout.
        assert_eq!(RestartBands::parse(&jpeg[..100]), None);
        let bands = RestartBands::parse(&jpeg).unwrap();
        let mut sub = Vec::new();
        // Truncated entropy data: the band's end is missing.
        let band = bands.band(100, 150);
        assert_eq!(
            bands.assemble(&jpeg[..jpeg.len() / 2], band, &mut sub),
            None
        );
        // A restart marker out of sequence.
        let mut bad = jpeg.clone();
        let rst = (bands.scan_at..bad.len() - 1)
            .find(|&i| bad[i] == 0xFF && bad[i + 1] == 0xD2)
            .unwrap();
        bad[rst + 1] = 0xD5;
        assert_eq!(bands.assemble(&bad, band, &mut sub), None);
        // Neither panics on any truncation.
        for cut in (0..jpeg.len()).step_by(97) {
            if let Some(b) = RestartBands::parse(&jpeg[..cut]) {
                let _ = b.assemble(&jpeg[..cut], b.band(40, 90), &mut sub);
            }
        }
    }
}
