//! The Zenoh side of a bridge: one session, a publisher per outgoing service, a subscriber per
//! incoming one, a liveliness token for this side and a liveliness subscriber for the remote.
//! Everything Zenoh delivers (on its own threads) becomes an [`Event`] on one channel, in
//! arrival order, and wakes the node.

use std::time::Duration;

use crossbeam_channel::{Receiver, Sender};
use rivals_node::Waker;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::BridgeError;
use crate::wire;

/// Where a bridge's session finds its peers.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Endpoints {
    /// Zenoh endpoints to listen on (`tcp/0.0.0.0:7447`).
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (`tcp/robot.local:7447`); retried until they answer.
    pub connect: Vec<String>,
    /// Find peers by Zenoh's multicast scouting too (off: only the endpoints above).
    pub scout: bool,
    /// How long a silent remote is presumed alive (Zenoh's lease): the bound on reporting a
    /// remote that died without closing its connection. A killed process closes its TCP
    /// connection, and is reported at once.
    pub lease: Duration,
}

/// What the link delivered.
#[derive(Debug)]
pub enum Event {
    /// A message for incoming service `index`, with the sender's type name.
    Sample { index: usize, schema: Option<String>, bytes: Vec<u8> },
    /// The remote's liveliness token appeared.
    Up,
    /// The remote's liveliness token went away (it stopped, died or its lease ran out).
    Down,
    /// Which remote subscribers match an outgoing service changed.
    Matching,
}

/// An open link.
pub struct Link {
    session: zenoh::Session,
    publishers: Vec<zenoh::pubsub::Publisher<'static>>,
    _token: zenoh::liveliness::LivelinessToken,
    events: Receiver<Event>,
}

fn zerr(what: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Link(format!("{what}: {e}"))
}

/// The session's configuration: peer mode, the endpoints, scouting, the lease.
fn config(endpoints: &Endpoints) -> Result<zenoh::Config, BridgeError> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
    let lease_ms = u64::try_from(endpoints.lease.as_millis()).unwrap_or(u64::MAX).max(1);
    let settings = [
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", list(&endpoints.listen)),
        ("connect/endpoints", list(&endpoints.connect)),
        ("scouting/multicast/enabled", endpoints.scout.to_string()),
        ("transport/link/tx/lease", lease_ms.to_string()),
    ];
    for (key, value) in settings {
        c.insert_json5(key, &value).map_err(|e| zerr(&format!("zenoh configuration {key} = {value}"), e))?;
    }
    Ok(c)
}

/// The schema part of an encoding (`application/octet-stream;rivals/Command/v1`), where the
/// sender put its payload's versioned type name.
fn schema_of(encoding: &Encoding) -> Option<String> {
    let text = encoding.to_string();
    text.split_once(';').map(|(_, schema)| schema.to_string())
}

impl Link {
    /// Opens the session and declares everything. `outgoing` are `(topic, type name)` sent;
    /// `incoming` topics are received. `side` is this bridge's name and `remote` the one it
    /// expects on `link`.
    pub fn open(endpoints: &Endpoints, link: &str, side: &str, remote: &str, outgoing: &[(&str, &str)], incoming: &[&str], waker: Waker) -> Result<Link, BridgeError> {
        let (tx, events) = crossbeam_channel::unbounded();
        let session = zenoh::open(config(endpoints)?).wait().map_err(|e| zerr(&format!("cannot open a zenoh session (listen {:?}, connect {:?})", endpoints.listen, endpoints.connect), e))?;
        let send = move |tx: &Sender<Event>, waker: &Waker, event: Event| {
            // The receiver lives as long as the link; a send after it is gone has no one to tell.
            if tx.send(event).is_ok() {
                waker.wake();
            }
        };
        for (index, topic) in incoming.iter().enumerate() {
            let (tx, waker) = (tx.clone(), waker.clone());
            session
                .declare_subscriber(wire::key(link, topic))
                .callback(move |sample| {
                    let schema = schema_of(sample.encoding());
                    send(&tx, &waker, Event::Sample { index, schema, bytes: sample.payload().to_bytes().into_owned() });
                })
                .background()
                .wait()
                .map_err(|e| zerr(&format!("cannot subscribe to {topic}"), e))?;
        }
        let mut publishers = Vec::new();
        for (topic, type_name) in outgoing {
            let publisher = session
                .declare_publisher(wire::key(link, topic))
                .encoding(Encoding::APPLICATION_OCTET_STREAM.with_schema(type_name.to_string()))
                .congestion_control(CongestionControl::Block)
                .express(true)
                .wait()
                .map_err(|e| zerr(&format!("cannot publish {topic}"), e))?;
            let (tx, waker) = (tx.clone(), waker.clone());
            publisher.matching_listener().callback(move |_| send(&tx, &waker, Event::Matching)).background().wait().map_err(|e| zerr(&format!("cannot watch the subscribers of {topic}"), e))?;
            publishers.push(publisher);
        }
        {
            let (tx, waker) = (tx.clone(), waker.clone());
            session
                .liveliness()
                .declare_subscriber(wire::presence_key(link, remote))
                .history(true)
                .callback(move |sample| send(&tx, &waker, if sample.kind() == SampleKind::Put { Event::Up } else { Event::Down }))
                .background()
                .wait()
                .map_err(|e| zerr(&format!("cannot watch the remote {remote:?}"), e))?;
        }
        // Declared last: once the remote sees this side, its subscribers above exist.
        let token = session.liveliness().declare_token(wire::presence_key(link, side)).wait().map_err(|e| zerr("cannot declare this side's presence", e))?;
        Ok(Link { session, publishers, _token: token, events })
    }

    /// Sends one message on outgoing service `index`; blocks while the link is congested
    /// (nothing is dropped).
    pub fn put(&self, index: usize, bytes: Vec<u8>) -> Result<(), BridgeError> {
        let publisher = self.publishers.get(index).ok_or_else(|| BridgeError::Link(format!("no outgoing service #{index}")))?;
        publisher.put(bytes).wait().map_err(|e| zerr(&format!("cannot send on {}", publisher.key_expr()), e))
    }

    /// True if every outgoing service has a subscriber on the remote side.
    pub fn matched(&self) -> Result<bool, BridgeError> {
        for p in &self.publishers {
            if !p.matching_status().wait().map_err(|e| zerr("cannot read the matching status", e))?.matching() {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// What arrived since the last call, oldest first. Never blocks.
    pub fn events(&self) -> crossbeam_channel::TryIter<'_, Event> {
        self.events.try_iter()
    }

    /// Closes the session (the remote sees this side go at once).
    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}
