//! The live view: [`ViewNode`] subscribes to services of a run and serves them to the Foxglove
//! app over the Foxglove WebSocket protocol (the `foxglove` SDK's server): camera frames as
//! `foxglove.RawImage`, percepts, commands (with each module's reliability) and trial events as
//! JSON with JSON Schemas. Samples are encoded only while a client subscribes to their channel,
//! camera frames at most `max_image_hz` per camera, so an unwatched view costs a copy-free drain.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};
use rivals_contract::layout::schema_json;
use rivals_contract::{TopicInfo, topics};
use rivals_node::{AnyInput, Ended, Flow, Io, Node, NodeError, Ports, Role, Settings};
use rivals_recording::Schema;
use rivals_recording::foxglove::{channel_schema, is_image, message_json};

/// The services a view serves by default.
pub const DEFAULT_TOPICS: &[&str] = &[
    "camera/passer/front",
    "camera/passer/omni",
    "camera/interceptor/front",
    "camera/interceptor/omni",
    "percept/passer",
    "percept/interceptor",
    "command/passer",
    "command/interceptor",
    "world/trial_events",
];

/// How a view is built.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Services to serve (empty: [`DEFAULT_TOPICS`]).
    pub topics: Vec<String>,
    /// Address to listen on.
    pub host: String,
    /// Port (0: any free one; the node prints the one it got).
    pub port: u16,
    /// Camera frames per second and camera at most (the others are skipped).
    pub max_image_hz: f64,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions { topics: Vec::new(), host: "127.0.0.1".into(), port: 8765, max_image_hz: 30.0 }
    }
}

/// One served service.
struct Served {
    input: AnyInput,
    info: &'static TopicInfo,
    schema: Schema,
    channel: Option<Arc<RawChannel>>,
    last_image: Option<Instant>,
}

/// The live view node.
pub struct ViewNode {
    ports: Ports,
    options: ViewOptions,
    served: Vec<Served>,
    context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    /// Wall clock minus monotonic clock, ns (Foxglove shows wall-clock times).
    clock_offset: i64,
    sent: u64,
}

impl ViewNode {
    /// A view of `options.topics`; an unknown service is an error naming it.
    pub fn new(options: ViewOptions) -> Result<ViewNode, NodeError> {
        let names: Vec<String> = if options.topics.is_empty() { DEFAULT_TOPICS.iter().map(|s| s.to_string()).collect() } else { options.topics.clone() };
        let mut ports = Ports::new();
        let mut served = Vec::new();
        for name in &names {
            let info = topics::find(name).ok_or_else(|| NodeError::logic(format!("--topics: unknown service {name:?}")))?;
            let schema_text = schema_json(info.type_name, info.size).ok_or_else(|| NodeError::logic(format!("{name}: no layout")))?;
            let schema = Schema::parse(schema_text.as_bytes()).map_err(NodeError::logic)?;
            served.push(Served { input: ports.input_named(info.name, Role::Wake)?, info, schema, channel: None, last_image: None });
        }
        if !(options.max_image_hz.is_finite() && options.max_image_hz > 0.0) {
            return Err(NodeError::logic(format!("--max-image-hz {}: must be a positive rate", options.max_image_hz)));
        }
        Ok(ViewNode { ports, options, served, context: Context::new(), server: None, clock_offset: 0, sent: 0 })
    }

    /// The port the server listens on, once started.
    pub fn port(&self) -> Option<u16> {
        self.server.as_ref().map(|s| s.port())
    }
}

impl Node for ViewNode {
    fn name(&self) -> &str {
        "view"
    }

    fn ports(&self) -> &Ports {
        &self.ports
    }

    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        let wall = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64);
        self.clock_offset = wall - rivals_contract::monotonic_ns() as i64;
        for s in &mut self.served {
            let (name, text) = channel_schema(&s.schema);
            let channel = ChannelBuilder::new(s.info.name)
                .context(&self.context)
                .message_encoding("json")
                .schema(foxglove::Schema::new(name, "jsonschema", text.into_bytes()))
                .build_raw()
                .map_err(|e| NodeError::port(s.info.name, format!("cannot make the Foxglove channel: {e}")))?;
            s.channel = Some(channel);
        }
        let server = WebSocketServer::new()
            .name(format!("rivals run {}", settings.run_id))
            .bind(self.options.host.clone(), self.options.port)
            .context(&self.context)
            .start_blocking()
            .map_err(|e| NodeError::logic(format!("cannot serve on {}:{}: {e}", self.options.host, self.options.port)))?;
        println!("view: serving run {} on ws://{}:{} (Foxglove: Open connection)", settings.run_id, self.options.host, server.port());
        self.server = Some(server);
        Ok(())
    }

    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        let offset = self.clock_offset;
        let wall = |ns: u64| ns.saturating_add_signed(offset);
        let image_gap = Duration::from_secs_f64(1.0 / self.options.max_image_hz);
        let mut failure = None;
        for s in &mut self.served {
            let channel = s.channel.clone().ok_or_else(|| NodeError::logic("the view was not started"))?;
            let image = is_image(&s.schema);
            loop {
                let mut sent = false;
                let got = io.recv_bytes(s.input, &mut |h, payload| {
                    // Encode only for a watching client, and images at a watchable rate.
                    if !channel.has_sinks() || (image && s.last_image.is_some_and(|t| t.elapsed() < image_gap)) {
                        return;
                    }
                    let mut data = Vec::with_capacity(core::mem::size_of_val(h) + payload.len());
                    data.extend_from_slice(bytemuck::bytes_of(h));
                    data.extend_from_slice(payload);
                    match message_json(&s.schema, s.info.name, &data, wall) {
                        Ok(body) => {
                            channel.log_with_meta(body.to_string().as_bytes(), PartialMetadata::with_log_time(wall(h.publish_ns)));
                            sent = true;
                        }
                        Err(e) => {
                            failure.get_or_insert(e);
                        }
                    }
                })?;
                if sent {
                    self.sent += 1;
                    if image {
                        s.last_image = Some(Instant::now());
                    }
                }
                if !got {
                    break;
                }
            }
        }
        match failure {
            Some(e) => Err(NodeError::logic(e)),
            None => Ok(Flow::Continue),
        }
    }

    fn stop<I: Io>(&mut self, _io: &mut I, _ended: Ended) -> Result<String, NodeError> {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        let served: BTreeMap<&str, ()> = self.served.iter().map(|s| (s.info.name, ())).collect();
        Ok(format!("view: {} messages served on {} channels", self.sent, served.len()))
    }
}
