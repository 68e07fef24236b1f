//! Metrics of the paper and of the node's health, all pure:
//! steering whiteness (W_cmd, W_eff), errors against ground truth (MAE,
//! RMSE), a fixed-size latency histogram, and whiteness over a sliding window.

pub mod errors;
pub mod latency;
pub mod whiteness;

pub use errors::ErrorStats;
pub use latency::{LatencyHistogram, RecentLatency};
pub use whiteness::{whiteness_deg_s, WindowedWhiteness};
