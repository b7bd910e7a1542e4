//! The farm's wire (DESIGN §5): every message between master and slaves as one serde
//! enum, [`Message`], bincode-encoded in length-delimited frames of at most
//! [`MAX_FRAME`] bytes ([`Conn`]); a version handshake with a shared-secret HMAC
//! challenge–response in both directions ([`handshake`]); TLS when a peer is off
//! loopback ([`tls`]). Decoding never allocates more than the frame it decodes.

#![forbid(unsafe_code)]

mod conn;
pub mod handshake;
pub mod rows;
pub mod shadows;
pub mod tls;
mod voxels;
mod wire;

pub use conn::{decode, encode, Conn, Io, Receiver, Sender};
pub use voxels::{Compressed, Voxels};
pub use wire::{ObjectWire, SceneWire, VolumeWire};

use brewster_geometry::Shape;
use brewster_math::View;
use brewster_render::Region;
use serde::{Deserialize, Serialize};

/// Protocol version; peers of another version are refused at the handshake. (4: a job
/// may be a whole frame, rendered as a stand-alone render renders it.)
pub const VERSION: u32 = 4;

/// Largest frame either side sends or accepts (bytes). Bigger payloads (slices, result
/// rows) are split into several messages.
pub const MAX_FRAME: usize = 96 << 20;

/// Payload size the senders aim for when they split data into messages.
pub const CHUNK_BYTES: usize = 8 << 20;

/// What a slave tells the master about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlaveInfo {
    /// Host name (for logs and the preview).
    pub host: String,
    /// Render threads it will use.
    pub threads: u32,
    /// Bytes it may hold of shipped volume data.
    pub memory_bytes: u64,
}

/// How the slave's renderer cuts the volume into blocks; the master computes what a
/// region needs with the same options.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobOptions {
    /// Memory budget of the slave's renderer, bytes.
    pub memory_budget: Option<u64>,
    /// Forced block thickness.
    pub block_slices: Option<usize>,
    /// BSP trees off.
    pub no_bsp: bool,
}

impl From<JobOptions> for brewster_render::ScanOptions {
    fn from(o: JobOptions) -> Self {
        brewster_render::ScanOptions {
            memory_budget: o.memory_budget,
            block_slices: o.block_slices,
            pass_rows: None,
            no_bsp: o.no_bsp,
            no_lean: false,
        }
    }
}

/// One region of one field of one frame, to be rendered by a slave.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Job {
    /// Unique per master run.
    pub id: u64,
    /// Frame (and field) name, for logs.
    pub name: String,
    /// The scene without voxels or shapes (those are shipped apart, once).
    pub scene: SceneWire,
    /// The field's camera.
    pub view: View,
    /// The pixels to render.
    pub region: Region,
    /// Blocking options.
    pub options: JobOptions,
    /// A shadow-map job: render these texels (`region`) of this light's map instead of
    /// a picture (`view` is the light's).
    pub shadow: Option<brewster_render::ShadowLayout>,
    /// The shadow maps (announced by [`Message::ShadowMaps`]) the region is lit with.
    pub maps: Option<u64>,
    /// Every slice was shipped: the slave renders the frame (a whole frame, or its
    /// `region` of one) as `brewster render` does — in core, its own shadow maps, its
    /// blocks and prepared volume kept for the next frame — rather than as a region read
    /// block by block from the slices it needs.
    pub whole: bool,
}

/// Counters of one rendered region.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TileStats {
    /// Primary rays.
    pub rays: u64,
    /// Volume samples.
    pub volume_samples: u64,
    /// Samples skipped as empty space.
    pub samples_skipped: u64,
    /// Ray–object tests.
    pub geometry_tests: u64,
    /// Blocks scanned.
    pub blocks_loaded: u64,
    /// Slices read from the shipped data.
    pub slices_read: u64,
    /// Seconds the render took.
    pub compute_s: f64,
    /// Seconds from starting the job (not counting time queued behind the job before
    /// it) to queuing the last row: compute plus any throttling.
    pub wall_s: f64,
}

/// Everything that crosses the wire.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Message {
    /// Slave → master, first message: version, who it is, and its challenge.
    Hello {
        /// The slave's [`VERSION`].
        version: u32,
        /// The slave's resources.
        info: SlaveInfo,
        /// Random challenge the master must answer (mutual authentication).
        nonce: [u8; 32],
    },
    /// Master → slave: its challenge, and its answer to the slave's.
    Challenge {
        /// Random, fresh per connection: an old answer cannot be replayed.
        nonce: [u8; 32],
        /// HMAC-SHA256 of the slave's nonce under the token.
        proof: [u8; 32],
    },
    /// Slave → master: the answer to the master's challenge.
    Proof {
        /// HMAC-SHA256 of both nonces under the token.
        mac: [u8; 32],
    },
    /// Master → slave: accepted, with the slave's id.
    Welcome {
        /// Id the master uses in logs and stats.
        slave: u32,
    },
    /// Either side: the connection is refused, and why.
    Refused {
        /// The cause.
        reason: String,
    },
    /// Either side: still alive.
    Heartbeat,
    /// Master → slave: a volume's geometry (its voxels follow as [`Message::Slices`]).
    Volume {
        /// Id used by slices and jobs.
        id: u64,
        /// Dimensions, spacing, origin.
        info: brewster_scene::VolumeInfo,
    },
    /// Master → slave: z-slices of a volume (layer 0: scalars, 1: labels).
    Slices {
        /// Volume id.
        volume: u64,
        /// Layer.
        layer: u8,
        /// Slice index and voxels.
        slices: Vec<(u32, Compressed)>,
    },
    /// Master → slave: forget these slices (both layers) to stay in the memory budget.
    Drop {
        /// Volume id.
        volume: u64,
        /// Slice indices.
        slices: Vec<u32>,
    },
    /// Master → slave: an object.
    Shape {
        /// Content hash of the shape.
        id: u64,
        /// The object.
        shape: Shape,
    },
    /// Master → slave: the shadow maps later jobs are lit with (their tiles follow as
    /// [`Message::ShadowTiles`]); replaces any earlier maps.
    ShadowMaps {
        /// Id jobs refer to.
        id: u64,
        /// One per shadow-casting light.
        layouts: Vec<brewster_render::ShadowLayout>,
    },
    /// Master → slave: tiles of a shadow map, packed by [`shadows::pack`].
    ShadowTiles {
        /// The maps' id.
        id: u64,
        /// Index of the light in the scene.
        light: u32,
        /// Tile index and its texels.
        tiles: Vec<(u32, Vec<u8>)>,
    },
    /// Slave → master: the texels of a shadow-map job, packed by [`shadows::pack`].
    ShadowPart {
        /// The job.
        job: u64,
        /// The texels.
        data: Vec<u8>,
    },
    /// Master → slave: render a region.
    Job(Box<Job>),
    /// Master → slave: a job is no longer wanted (another copy finished first).
    Cancel {
        /// The job.
        job: u64,
    },
    /// Master → slave: the render is over; exit.
    Shutdown,
    /// Slave → master: rendered rows of a job's region, from its row `y0` (relative),
    /// packed by [`rows::pack_rows`].
    Rows {
        /// The job.
        job: u64,
        /// First row of this chunk, relative to the region.
        y0: u32,
        /// Rows in this chunk.
        rows: u32,
        /// Colour, coverage, depth and cost, compressed.
        data: Vec<u8>,
    },
    /// Slave → master: all rows of a job were sent.
    Done {
        /// The job.
        job: u64,
        /// Counters and times.
        stats: TileStats,
    },
    /// Slave → master: the job failed.
    Failed {
        /// The job.
        job: u64,
        /// Why.
        message: String,
    },
}

/// Why a connection failed.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// Socket error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The peer's frame could not be decoded.
    #[error("garbled message: {0}")]
    Decode(String),
    /// A message does not fit in a frame.
    #[error("message of {0} bytes exceeds the frame limit of {MAX_FRAME} bytes")]
    TooBig(usize),
    /// The peer closed the connection.
    #[error("connection closed by the peer")]
    Closed,
    /// The peer speaks another protocol version.
    #[error("protocol version {theirs} is not ours ({VERSION})")]
    Version {
        /// Theirs.
        theirs: u32,
    },
    /// Authentication failed or the peer refused us.
    #[error("{0}")]
    Refused(String),
    /// The peer sent something out of turn.
    #[error("unexpected message: {0}")]
    Unexpected(String),
    /// The peer did not answer in time.
    #[error("no answer within {0:?}")]
    Timeout(std::time::Duration),
    /// TLS set-up failed.
    #[error("TLS: {0}")]
    Tls(String),
}

impl Message {
    /// A short name for logs.
    pub fn kind(&self) -> &'static str {
        match self {
            Message::Hello { .. } => "hello",
            Message::Challenge { .. } => "challenge",
            Message::Proof { .. } => "proof",
            Message::Welcome { .. } => "welcome",
            Message::Refused { .. } => "refused",
            Message::Heartbeat => "heartbeat",
            Message::Volume { .. } => "volume",
            Message::Slices { .. } => "slices",
            Message::Drop { .. } => "drop",
            Message::Shape { .. } => "shape",
            Message::ShadowMaps { .. } => "shadow maps",
            Message::ShadowTiles { .. } => "shadow tiles",
            Message::ShadowPart { .. } => "shadow part",
            Message::Job(_) => "job",
            Message::Cancel { .. } => "cancel",
            Message::Shutdown => "shutdown",
            Message::Rows { .. } => "rows",
            Message::Done { .. } => "done",
            Message::Failed { .. } => "failed",
        }
    }
}
