//! A PM QoS CPU latency request (`/dev/cpu_dma_latency`), held for as long
//! as the node runs (`io.cpu_dma_latency_us`).
//!
//! Writing a value of N µs to the device and keeping it open tells the
//! kernel's cpuidle governors not to enter idle states that take longer
//! than N µs to leave; closing it (drop) withdraws the request. 0 keeps
//! idle CPUs polling instead of halting. The inference thread sleeps
//! between camera frames, and a CPU that went deep idle, or a vCPU that
//! halted, decodes and infers the next frame cold (`docs/performance.md`,
//! section 2). The device is root's (mode 0600); `systemd/README.md` says
//! how to let the service open it.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::Path;

/// The kernel's device.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// `io.cpu_dma_latency_us`: a failed request is logged, not fatal (the node
/// only runs with more latency, as without it).
pub fn hold_or_warn(latency_us: u32) -> Option<CpuLatencyRequest> {
    match CpuLatencyRequest::hold(latency_us) {
        Ok(r) => {
            tracing::info!(latency_us, "holding a CPU latency request ({DEVICE})");
            Some(r)
        }
        Err(e) => {
            tracing::warn!(
                latency_us,
                "io.cpu_dma_latency_us: cannot open {DEVICE}: {e}; running without \
                 (systemd/README.md: Real-time options)"
            );
            None
        }
    }
}

/// The open request; dropping it withdraws it.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: File,
    latency_us: u32,
}

impl CpuLatencyRequest {
    /// Requests `latency_us` on [`DEVICE`].
    pub fn hold(latency_us: u32) -> io::Result<Self> {
        Self::hold_at(Path::new(DEVICE), latency_us)
    }

    /// Requests `latency_us` on `device` (the value as a native-endian
    /// 32-bit integer, as the kernel reads it).
    pub fn hold_at(device: &Path, latency_us: u32) -> io::Result<Self> {
        let value = i32::try_from(latency_us)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "latency too large"))?;
        let mut file = OpenOptions::new().write(true).open(device)?;
        file.write_all(&value.to_ne_bytes())?;
        Ok(Self {
            _file: file,
            latency_us,
        })
    }

    pub fn latency_us(&self) -> u32 {
        self.latency_us
    }
}

/// The latency the kernel currently enforces, in µs (the smallest of all
/// requests; 2 000 000 000 when there is none).
pub fn current_limit_us(device: &Path) -> io::Result<i32> {
    let mut buf = [0u8; 4];
    File::open(device)?.read_exact(&mut buf)?;
    Ok(i32::from_ne_bytes(buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The value goes out as the kernel reads it: 4 native-endian bytes.
    #[test]
    fn writes_the_value_as_a_native_i32() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("dev");
        std::fs::write(&path, b"").unwrap();
        let r = CpuLatencyRequest::hold_at(&path, 20).unwrap();
        assert_eq!(r.latency_us(), 20);
        assert_eq!(std::fs::read(&path).unwrap(), 20i32.to_ne_bytes());
        let e = CpuLatencyRequest::hold_at(&dir.path().join("missing"), 0).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::NotFound);
    }

    /// Against the real kernel, where this machine lets us open the device
    /// (root; CI runs as root): the request holds while the value is open
    /// and is withdrawn on drop.
    #[test]
    fn the_kernel_enforces_the_request_while_it_is_held() {
        let device = Path::new(DEVICE);
        let Ok(before) = current_limit_us(device) else {
            eprintln!("SKIP: {DEVICE} cannot be read here");
            return;
        };
        let r = match CpuLatencyRequest::hold(0) {
            Ok(r) => r,
            Err(e) if e.kind() == io::ErrorKind::PermissionDenied => {
                eprintln!("SKIP: {DEVICE}: {e}");
                return;
            }
            Err(e) => panic!("{DEVICE}: {e}"),
        };
        assert_eq!(current_limit_us(device).unwrap(), 0);
        drop(r);
        assert_eq!(current_limit_us(device).unwrap(), before);
    }
}
