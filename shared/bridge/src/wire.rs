//! What crosses the link: the 40-byte [`Header`] followed by the payload's used bytes (the same
//! bytes a recording stores), under the key `rivals/<link>/<topic>`, with the payload's
//! versioned type name as the Zenoh encoding's schema. The receiving side checks all of it
//! before anything is published locally ([`check`]).

use bytemuck::Zeroable;
use rivals_contract::{Header, LAYOUT_VERSION, Sample, Topic, TopicVisitor, topics};

use crate::BridgeError;

/// Bytes of the header on the wire.
pub const HEADER_BYTES: usize = size_of::<Header>();

/// The key of `topic` on the link `link`.
pub fn key(link: &str, topic: &str) -> String {
    format!("rivals/{link}/{topic}")
}

/// The liveliness key of the bridge `side` on `link`.
pub fn presence_key(link: &str, side: &str) -> String {
    format!("rivals/{link}/bridge/{side}")
}

/// One message: header, then payload bytes.
pub fn encode(header: &Header, payload: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER_BYTES + payload.len());
    bytes.extend_from_slice(bytemuck::bytes_of(header));
    bytes.extend_from_slice(payload);
    bytes
}

/// A message that passed [`check`]: its header and payload bytes.
#[derive(Debug, PartialEq)]
pub struct Checked<'a> {
    /// The sender's header (its frame and origin time are kept when republished).
    pub header: Header,
    /// The payload's used bytes.
    pub payload: &'a [u8],
    /// True for the sample that ends the run.
    pub ends_run: bool,
}

/// Checks the messages received for one service: the sender's type name (`schema`) must be
/// this build's, the header's layout version this build's, the payload no larger than the type
/// and exactly its used bytes, and the sample must pass the contract's own [`Sample::check`].
/// Anything else is a remote built from another version (or garbage), and is refused. The
/// sample is checked in a buffer allocated once (a camera frame type is most of a megabyte).
pub struct Checker {
    topic: &'static str,
    typed: Box<dyn TypedCheck>,
}

impl Checker {
    /// The checker of `topic`.
    pub fn new(topic: &str) -> Result<Checker, BridgeError> {
        let info = topics::find(topic).ok_or_else(|| BridgeError::topic(topic, "no such topic in the contract"))?;
        let typed = topics::visit(info.name, MakeCheck).ok_or_else(|| BridgeError::topic(topic, "no such topic in the contract"))?;
        Ok(Checker { topic: info.name, typed })
    }

    /// Checks one message (see the type's docs).
    pub fn check<'a>(&mut self, schema: Option<&str>, bytes: &'a [u8]) -> Result<Checked<'a>, BridgeError> {
        self.typed.check(self.topic, schema, bytes)
    }
}

impl std::fmt::Debug for Checker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Checker({})", self.topic)
    }
}

trait TypedCheck: Send {
    fn check<'a>(&mut self, topic: &str, schema: Option<&str>, bytes: &'a [u8]) -> Result<Checked<'a>, BridgeError>;
}

/// The scratch sample of one type.
struct Scratch<T: Sample>(Box<T>);

struct MakeCheck;
impl TopicVisitor for MakeCheck {
    type Output = Box<dyn TypedCheck>;
    fn visit<T: Sample>(self, _topic: &Topic<T>) -> Self::Output {
        Box::new(Scratch::<T>(bytemuck::zeroed_box()))
    }
}

impl<T: Sample> TypedCheck for Scratch<T> {
    fn check<'a>(&mut self, topic: &str, schema: Option<&str>, bytes: &'a [u8]) -> Result<Checked<'a>, BridgeError> {
        let refuse = |why: String| Err(BridgeError::mismatch(topic, why));
        match schema {
            Some(s) if s == T::TYPE_NAME => {}
            Some(s) => return refuse(format!("the remote sends {s}, this build has {} (rebuild both hosts from the same source)", T::TYPE_NAME)),
            None => return refuse(format!("the remote sends no type name (this build has {})", T::TYPE_NAME)),
        }
        let Some((head, payload)) = bytes.split_at_checked(HEADER_BYTES) else {
            return refuse(format!("{} bytes: shorter than the {HEADER_BYTES}-byte header", bytes.len()));
        };
        let header: Header = bytemuck::pod_read_unaligned(head);
        if header.layout_version != LAYOUT_VERSION {
            return refuse(format!("layout version {} from the remote, {LAYOUT_VERSION} in this build (rebuild both hosts from the same source)", header.layout_version));
        }
        if payload.len() > size_of::<T>() {
            return refuse(format!("a payload of {} bytes, larger than {} ({} bytes)", payload.len(), T::TYPE_NAME, size_of::<T>()));
        }
        // Bytes past the payload keep an earlier sample's: the used bytes are all a sample
        // means, and they are checked below.
        bytemuck::bytes_of_mut(self.0.as_mut())[..payload.len()].copy_from_slice(payload);
        let sample: &T = &self.0;
        if sample.used_bytes() != payload.len() {
            return refuse(format!("{} payload bytes where the sample uses {}", payload.len(), sample.used_bytes()));
        }
        if let Err(e) = sample.check() {
            return refuse(format!("a sample that fails the contract's check: {e}"));
        }
        Ok(Checked { header, payload, ends_run: sample.ends_run() })
    }
}

/// True if `payload` (a sample of `topic`, already checked by the port that received it) ends
/// the run: only trial events can.
pub fn ends_run(topic: &str, payload: &[u8]) -> bool {
    if topic != topics::TRIAL_EVENTS.name {
        return false;
    }
    let mut event = rivals_contract::TrialEvent::zeroed();
    let n = payload.len().min(size_of::<rivals_contract::TrialEvent>());
    bytemuck::bytes_of_mut(&mut event)[..n].copy_from_slice(&payload[..n]);
    rivals_contract::Sample::ends_run(&event)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rivals_contract::{Command, TrialEvent};

    fn header(frame: u64) -> Header {
        Header { frame, seq: 3, publish_ns: 10, origin_ns: 7, layout_version: LAYOUT_VERSION, reserved: 0 }
    }

    #[test]
    fn a_message_round_trips_and_keeps_its_header() {
        let command = Command::zeroed();
        let bytes = encode(&header(5), bytemuck::bytes_of(&command));
        let checked = Checker::new(topics::COMMAND_PASSER.name).unwrap().check(Some(Command::TYPE_NAME), &bytes).unwrap();
        assert_eq!(checked.header, header(5));
        assert_eq!(checked.payload, bytemuck::bytes_of(&command));
        assert!(!checked.ends_run);
    }

    #[test]
    fn another_type_name_layout_version_or_size_is_refused_naming_the_topic() {
        let command = Command::zeroed();
        let good = encode(&header(1), bytemuck::bytes_of(&command));
        let mut c = Checker::new(topics::COMMAND_PASSER.name).unwrap();
        let e = c.check(Some("rivals/Command/v0"), &good).unwrap_err().to_string();
        assert!(e.contains("command/passer") && e.contains("rivals/Command/v0") && e.contains(Command::TYPE_NAME), "{e}");
        let mut old = header(1);
        old.layout_version = LAYOUT_VERSION + 1;
        let e = c.check(Some(Command::TYPE_NAME), &encode(&old, bytemuck::bytes_of(&command))).unwrap_err().to_string();
        assert!(e.contains("layout version"), "{e}");
        let mut long = good.clone();
        long.push(0);
        assert!(c.check(Some(Command::TYPE_NAME), &long).unwrap_err().to_string().contains("larger than"));
        assert!(c.check(Some(Command::TYPE_NAME), &good[..10]).unwrap_err().to_string().contains("shorter"));
        assert!(c.check(None, &good).is_err());
        // Another topic's type under this topic's key.
        assert!(Checker::new(topics::TRIAL_EVENTS.name).unwrap().check(Some(Command::TYPE_NAME), &good).is_err());
        assert!(Checker::new("no/such").is_err());
        let mut end = TrialEvent::zeroed();
        assert!(!ends_run(topics::TRIAL_EVENTS.name, bytemuck::bytes_of(&end)));
        end.kind = rivals_contract::TrialEventKind::RunEnd as u8;
        assert!(ends_run(topics::TRIAL_EVENTS.name, bytemuck::bytes_of(&end)));
        assert!(!ends_run(topics::COMMAND_PASSER.name, bytemuck::bytes_of(&end)));
    }
}
