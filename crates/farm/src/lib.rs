//! The render farm (DESIGN §5, paper §3.1): a master that runs the scene script, cuts
//! every field of every frame into one region per slave sized to the slave's measured
//! throughput, ships each slave only the blocks and objects its region sees, and
//! reassembles the results; slaves that render those regions with the whole pipeline
//! and send the pixels back (Send_Image).
//!
//! - `master/`: connections, the scheduler (dispatch, re-issue, exclusion,
//!   duplication of stragglers), shipping with a mirror of each slave's cache.
//! - `slave.rs`: connect, authenticate, hold shipped data, render, reconnect.
//! - `partition.rs`: the load equaliser as pure functions, and its simulation.
//! - `registry.rs` / `shipped.rs`: the two ends of shipping.

#![forbid(unsafe_code)]

pub mod groups;
pub mod master;
pub mod partition;
mod registry;
mod shipped;
pub mod slave;

pub use master::{
    Deliver, FarmReport, FrameItem, Master, MasterConfig, SlaveReport, Split, ViewsFn,
};
pub use slave::{run_slave, SlaveConfig};

/// Why the farm cannot render.
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    /// The scene holds an object class that cannot be described for shipping.
    #[error("object {0} of the scene cannot be shipped to slaves (not a built-in object class)")]
    Unshippable(usize),
    /// A volume could not be read for shipping.
    #[error(transparent)]
    Volume(#[from] brewster_volume::VolumeError),
    /// The scene cannot be rendered.
    #[error(transparent)]
    Render(#[from] brewster_render::RenderError),
    /// A network error outside any one slave's connection.
    #[error(transparent)]
    Wire(#[from] brewster_protocol::WireError),
    /// Binding the listening socket failed.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address.
        addr: std::net::SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The configuration is unsafe or inconsistent.
    #[error("{0}")]
    Config(String),
    /// Every slave failed a job three times.
    #[error("{job}: failed on every slave ({failures} failures; last error: {last})")]
    JobFailed {
        /// The job's frame and region.
        job: String,
        /// The failures per slave.
        failures: String,
        /// The last failure.
        last: String,
    },
    /// No slave joined (or all were lost) for too long.
    #[error("no slave available for {0:?}")]
    NoSlaves(std::time::Duration),
    /// The field views could not be made.
    #[error("{0}")]
    Views(String),
    /// A bug.
    #[error("internal error: {0}")]
    Internal(String),
}
