//! Recordings of runs as MCAP files.
//!
//! Conventions (what makes a recording self-describing):
//! * one channel per service, topic = the service name (`camera/passer/front`), message
//!   encoding [`MESSAGE_ENCODING`]; channel metadata holds the type name, the payload size and
//!   the QoS;
//! * one schema per sample type, encoding [`SCHEMA_ENCODING`]: JSON with the type name, layout
//!   version, size and every field of the header and the payload with its offset and type
//!   ([`rivals_contract::layout`]);
//! * a message = the 40-byte user header followed by the payload bytes (a camera frame: only
//!   the used part of the image); log time = receive time, publish time = the header's
//!   `publish_ns` (CLOCK_MONOTONIC); camera frame channels are delta-coded against the
//!   channel's previous frame (encoding [`DELTA_ENCODING`], see [`delta`]): the reader hands
//!   out the decoded bytes;
//! * sequence gaps seen by the recorder are messages on [`GAP_TOPIC`] (JSON);
//! * a finished recording ends with a metadata record [`SUMMARY_NAME`] (counts, gaps, run id);
//!   a recording without it was cut short (the recorder was killed), and is read up to its
//!   last complete chunk;
//! * a recorder of a run with recovery states marks each trial boundary it made durable with a
//!   metadata record [`BOUNDARY_NAME`] (`trial`, `frame`: the first frame after the boundary).
//!   A restarted run records into a new segment, `<stem>.after-trial-<k>.mcap`; opening the
//!   first segment reads the chain as one recording ([`Recording::open`]).

pub mod decode;
pub mod delta;
pub mod error;
pub mod foxglove;
pub mod mcap_file;
pub mod reader;
pub mod writer;

pub use decode::{Decoded, Schema};
pub use error::RecordingError;
pub use reader::{ChannelInfo, Recording};
pub use writer::{Compression, Stamp, Writer, WriterStats};

/// Message encoding of the sample channels.
pub const MESSAGE_ENCODING: &str = "rivals-raw";
/// Message encoding of the delta-coded sample channels (camera frames): the header as in
/// [`MESSAGE_ENCODING`], the payload coded against the channel's previous one ([`delta`]).
pub const DELTA_ENCODING: &str = "rivals-delta";

/// True for the sample types a recording delta-codes: camera frames (large, and mostly the
/// same from one frame to the next).
pub fn delta_coded(type_name: &str) -> bool {
    type_name == <rivals_contract::CameraFrame as rivals_contract::Sample>::TYPE_NAME
}
/// Schema encoding of the sample types.
pub const SCHEMA_ENCODING: &str = "rivals-layout+json";
/// Channel of the recorder's gap reports.
pub const GAP_TOPIC: &str = "rivals/gaps";
/// Name of the metadata record a finished recording ends with.
pub const SUMMARY_NAME: &str = "rivals.recording";
/// Name of the metadata record with the clocks when the recorder started (`realtime_ns`,
/// `monotonic_ns`): log times are monotonic; their difference dates them.
pub const CLOCK_NAME: &str = "rivals.clock";
/// Name of the metadata records that mark a trial boundary made durable.
pub const BOUNDARY_NAME: &str = "rivals.boundary";
/// Infix of the later segments of a recording: `<stem>.after-trial-<k:06>.mcap`.
pub const SEGMENT_INFIX: &str = ".after-trial-";
