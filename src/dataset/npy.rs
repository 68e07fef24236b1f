//! numpy `.npy` files of uint8 images, written as they stream in
//! (`docs/dataset-format.md`): the header carries a padded shape that is
//! rewritten in place, at the same length, once the row count is known.

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

/// Bytes of the header, magic included (a multiple of 64, as numpy writes).
const HEADER_LEN: usize = 128;

/// The `.npy` v1.0 header of a C-order uint8 array of `shape`.
pub fn header(shape: &[usize]) -> io::Result<Vec<u8>> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let dict = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': {shape}, }}");
    let body = HEADER_LEN - 10;
    if dict.len() + 1 > body {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "npy header too long",
        ));
    }
    let mut out = Vec::with_capacity(HEADER_LEN);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(body as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(HEADER_LEN - 1, b' ');
    out.push(b'\n');
    Ok(out)
}

/// A `.npy` file of rows of `row_shape` uint8, appended one row at a time.
pub struct NpyWriter {
    file: BufWriter<File>,
    row_shape: Vec<usize>,
    row_len: usize,
    rows: usize,
}

impl NpyWriter {
    pub fn create(path: &Path, row_shape: &[usize]) -> io::Result<Self> {
        let mut file = BufWriter::with_capacity(1 << 20, File::create(path)?);
        let mut shape = vec![0];
        shape.extend_from_slice(row_shape);
        file.write_all(&header(&shape)?)?;
        Ok(Self {
            file,
            row_shape: row_shape.to_vec(),
            row_len: row_shape.iter().product(),
            rows: 0,
        })
    }

    /// Appends one row (exactly the row's size).
    pub fn push(&mut self, row: &[u8]) -> io::Result<()> {
        if row.len() != self.row_len {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("row of {} bytes, expected {}", row.len(), self.row_len),
            ));
        }
        self.file.write_all(row)?;
        self.rows += 1;
        Ok(())
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Rewrites the header with the final row count and closes the file.
    pub fn finish(mut self) -> io::Result<usize> {
        let mut shape = vec![self.rows];
        shape.extend_from_slice(&self.row_shape);
        let header = header(&shape)?;
        self.file.flush()?;
        let mut file = self.file.into_inner().map_err(|e| e.into_error())?;
        file.seek(SeekFrom::Start(0))?;
        file.write_all(&header)?;
        file.sync_all()?;
        Ok(self.rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_are_numpy_s_and_keep_their_length() {
        let h = header(&[0, 68, 264, 3]).unwrap();
        assert_eq!(h.len(), HEADER_LEN);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(u16::from_le_bytes([h[8], h[9]]) as usize, HEADER_LEN - 10);
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(text
            .starts_with("{'descr': '|u1', 'fortran_order': False, 'shape': (0, 68, 264, 3), }"));
        assert!(text.ends_with(" \n"));
        assert_eq!(header(&[123_456, 68, 264, 3]).unwrap().len(), HEADER_LEN);
        assert!(std::str::from_utf8(&header(&[7]).unwrap()[10..])
            .unwrap()
            .contains("(7,)"));
    }

    #[test]
    fn rows_stream_in_and_the_shape_is_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let mut w = NpyWriter::create(&path, &[2, 3]).unwrap();
        w.push(&[1, 2, 3, 4, 5, 6]).unwrap();
        w.push(&[7, 8, 9, 10, 11, 12]).unwrap();
        assert!(w.push(&[0; 5]).is_err());
        assert_eq!(w.finish().unwrap(), 2);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len(), HEADER_LEN + 12);
        let text = std::str::from_utf8(&bytes[10..HEADER_LEN]).unwrap();
        assert!(text.contains("'shape': (2, 2, 3)"), "{text}");
        assert_eq!(
            &bytes[HEADER_LEN..],
            &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
        );
    }
}
