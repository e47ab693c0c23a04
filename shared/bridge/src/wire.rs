//! What crosses the link: the 40-byte [`Header`] followed by the payload's used bytes (the same
//! bytes a recording stores), under the key `rivals/<link>/<topic>`, with the payload's
//! versioned type name as the Zenoh encoding's schema. The receiving side checks all of it
//! before anything is published locally ([`check`]).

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

/// Checks a message received for `topic`: the sender's type name (`schema`) must be this
/// build's, the header's layout version this build's, the payload no larger than the type and
/// exactly its used bytes, and the sample must pass the contract's own [`Sample::check`].
/// Anything else is a remote built from another version (or garbage), and is refused.
pub fn check<'a>(topic: &'static str, schema: Option<&str>, bytes: &'a [u8]) -> Result<Checked<'a>, BridgeError> {
    topics::visit(topic, Check { schema, bytes }).unwrap_or_else(|| Err(BridgeError::topic(topic, "no such topic in the contract")))
}

struct Check<'s, 'a> {
    schema: Option<&'s str>,
    bytes: &'a [u8],
}

impl<'a> TopicVisitor for Check<'_, 'a> {
    type Output = Result<Checked<'a>, BridgeError>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        let refuse = |why: String| Err(BridgeError::mismatch(topic.name, why));
        match self.schema {
            Some(s) if s == T::TYPE_NAME => {}
            Some(s) => return refuse(format!("the remote sends {s}, this build has {} (rebuild both hosts from the same source)", T::TYPE_NAME)),
            None => return refuse(format!("the remote sends no type name (this build has {})", T::TYPE_NAME)),
        }
        let Some((head, payload)) = self.bytes.split_at_checked(HEADER_BYTES) else {
            return refuse(format!("{} bytes: shorter than the {HEADER_BYTES}-byte header", self.bytes.len()));
        };
        let header: Header = bytemuck::pod_read_unaligned(head);
        if header.layout_version != LAYOUT_VERSION {
            return refuse(format!("layout version {} from the remote, {LAYOUT_VERSION} in this build (rebuild both hosts from the same source)", header.layout_version));
        }
        if payload.len() > size_of::<T>() {
            return refuse(format!("a payload of {} bytes, larger than {} ({} bytes)", payload.len(), T::TYPE_NAME, size_of::<T>()));
        }
        let mut sample = T::zeroed();
        bytemuck::bytes_of_mut(&mut sample)[..payload.len()].copy_from_slice(payload);
        if sample.used_bytes() != payload.len() {
            return refuse(format!("{} payload bytes where the sample uses {}", payload.len(), sample.used_bytes()));
        }
        if let Err(e) = sample.check() {
            return refuse(format!("a sample that fails the contract's check: {e}"));
        }
        Ok(Checked { header, payload, ends_run: sample.ends_run() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use rivals_contract::{Command, TrialEvent};

    fn header(frame: u64) -> Header {
        Header { frame, seq: 3, publish_ns: 10, origin_ns: 7, layout_version: LAYOUT_VERSION, reserved: 0 }
    }

    #[test]
    fn a_message_round_trips_and_keeps_its_header() {
        let command = Command::zeroed();
        let bytes = encode(&header(5), bytemuck::bytes_of(&command));
        let checked = check(topics::COMMAND_PASSER.name, Some(Command::TYPE_NAME), &bytes).unwrap();
        assert_eq!(checked.header, header(5));
        assert_eq!(checked.payload, bytemuck::bytes_of(&command));
        assert!(!checked.ends_run);
    }

    #[test]
    fn another_type_name_layout_version_or_size_is_refused_naming_the_topic() {
        let command = Command::zeroed();
        let good = encode(&header(1), bytemuck::bytes_of(&command));
        let topic = topics::COMMAND_PASSER.name;
        let e = check(topic, Some("rivals/Command/v0"), &good).unwrap_err().to_string();
        assert!(e.contains("command/passer") && e.contains("rivals/Command/v0") && e.contains(Command::TYPE_NAME), "{e}");
        let mut old = header(1);
        old.layout_version = LAYOUT_VERSION + 1;
        let e = check(topic, Some(Command::TYPE_NAME), &encode(&old, bytemuck::bytes_of(&command))).unwrap_err().to_string();
        assert!(e.contains("layout version"), "{e}");
        let mut long = good.clone();
        long.push(0);
        assert!(check(topic, Some(Command::TYPE_NAME), &long).unwrap_err().to_string().contains("larger than"));
        assert!(check(topic, Some(Command::TYPE_NAME), &good[..10]).unwrap_err().to_string().contains("shorter"));
        assert!(check(topic, None, &good).is_err());
        // Another topic's type under this topic's key.
        assert!(check(topics::TRIAL_EVENTS.name, Some(Command::TYPE_NAME), &good).is_err());
        let _ = TrialEvent::zeroed();
    }
}
