//! Real-time mode (see below).

use std::path::PathBuf;

/// Options of a real-time run.
#[derive(Clone, Debug)]
pub struct RealtimeOptions {
    pub scenario: PathBuf,
    pub params: Option<PathBuf>,
    pub out: PathBuf,
    pub can: Option<String>,
    pub node_bin: Option<PathBuf>,
    pub external_node: bool,
    pub quiet: bool,
}

pub fn run_cli(_o: &RealtimeOptions) -> anyhow::Result<()> {
    anyhow::bail!("real-time mode: not yet")
}
