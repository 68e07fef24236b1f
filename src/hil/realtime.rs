//! Real-time mode: **not implemented** (docs/hil.md, "Real-time mode").
//! The design it should follow: the node under test is an unmodified
//! `e2e-steer run --can IFACE` process; the harness runs the same
//! [`crate::sim::world::HilWorld`] on the wall clock as the PACMod on
//! SocketCAN, publishes the rendered JPEGs and the poses over DDS, sends
//! the engage requests, and scores what it observes (STEERING_CMD on the
//! bus, the node's interventions topic) with the same `sim::score`.

use std::path::PathBuf;

/// Options of a real-time run (what the command line already accepts).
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

/// Fails: the real-time mode does not exist yet.
pub fn run_cli(o: &RealtimeOptions) -> anyhow::Result<()> {
    anyhow::bail!(
        "hil: the real-time mode (against an `e2e-steer run --can IFACE` process) is not \
         implemented yet; run the scenario in process with `e2e-steer hil --scenario {} --fast` \
         (docs/hil.md)",
        o.scenario.display()
    )
}
