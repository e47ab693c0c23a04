//! What a node sees of the world: [`Io`], and [`Wired`], the port table both runtimes build
//! from a node's declaration over their [`Transport`] (iceoryx2 or memory).

use core::any::Any;
use core::marker::PhantomData;

use rivals_contract::{Header, LAYOUT_VERSION, Sample, Topic, TopicVisitor, topics};

use crate::NodeError;
use crate::ports::{AnyInput, AnyOutput, Input, Output, Ports, Role};

/// A received sample: its header and payload, borrowed from the transport until dropped.
pub trait Delivered<T> {
    /// The header.
    fn header(&self) -> &Header;
    /// The payload.
    fn payload(&self) -> &T;
}

/// A node's access to its ports.
pub trait Io {
    /// A received sample of type `T`.
    type Msg<T: Sample>: Delivered<T>;

    /// Takes the oldest queued sample of `input`, if any. Never blocks.
    fn recv<T: Sample>(&mut self, input: Input<T>) -> Result<Option<Self::Msg<T>>, NodeError>;

    /// Publishes on `output`: `write` fills the slot in place (it holds whatever bytes the slot
    /// last held: write every field you need). `origin_ns` is the capture time of the camera
    /// frame the sample derives from (`None` for a source: the publish time).
    fn send_with<T: Sample>(&mut self, output: Output<T>, frame: u64, origin_ns: Option<u64>, write: impl FnOnce(&mut T) -> Result<(), NodeError>) -> Result<(), NodeError>;

    /// Publishes a small sample by value.
    fn send<T: Sample>(&mut self, output: Output<T>, frame: u64, origin_ns: Option<u64>, value: T) -> Result<(), NodeError> {
        self.send_with(output, frame, origin_ns, |slot| {
            *slot = value;
            Ok(())
        })
    }

    /// The header of the next sample of `input`, which stays queued (held) for the next
    /// [`Io::recv`]: a node can pair samples of several inputs without holding them itself.
    fn peek(&mut self, input: AnyInput) -> Result<Option<Header>, NodeError>;

    /// Drops the next sample of `input` (after a [`Io::peek`]).
    fn discard(&mut self, input: AnyInput) -> Result<(), NodeError>;

    /// Takes the oldest queued sample of an untyped input as header and used payload bytes.
    /// Returns false if none was queued.
    fn recv_bytes(&mut self, input: AnyInput, f: &mut dyn FnMut(&Header, &[u8])) -> Result<bool, NodeError>;

    /// Publishes payload bytes (at most the type's size: a recorded or bridged sample) on an
    /// untyped output. `origin_ns` as in [`Io::send_with`] (a bridge keeps the original's).
    fn send_bytes(&mut self, output: AnyOutput, frame: u64, origin_ns: Option<u64>, payload: &[u8]) -> Result<(), NodeError>;

    /// Samples lost on `input` so far (sequence gaps).
    fn gaps(&self, input: AnyInput) -> u64;

    /// Samples received on `input` so far.
    fn received(&self, input: AnyInput) -> u64;

    /// Counts a sample of `input` the node refused (a stale frame, a state out of its space):
    /// it shows in the input's report next to those the ports refused themselves.
    fn reject(&mut self, input: AnyInput);

    /// Samples of `input` refused so far: by the port (failed [`Sample::check`], another layout
    /// version), by the runtime (a frame from the future at a barrier) or by the node.
    fn rejected(&self, input: AnyInput) -> u64;
}

/// A transport's typed receive end.
pub trait RawInput<T: Sample>: 'static {
    /// A received sample.
    type Msg: Delivered<T> + 'static;
    /// The oldest queued sample. Never blocks.
    fn receive(&self) -> Result<Option<Self::Msg>, NodeError>;
    /// True if a sample is queued.
    fn has_data(&self) -> bool;
    /// Sequence gaps so far.
    fn gaps(&self) -> u64;
    /// Samples received so far.
    fn received(&self) -> u64;
}

/// A transport's typed send end.
pub trait RawOutput<T: Sample>: 'static {
    /// Loans a slot, lets `write` fill it, stamps the header and sends. Returns the header sent.
    fn send_with(&self, frame: u64, origin_ns: Option<u64>, write: &mut dyn FnMut(&mut T) -> Result<(), NodeError>) -> Result<Header, NodeError>;
    /// Receivers connected now.
    fn subscribers(&self) -> usize;
}

/// Where ports come from: iceoryx2 services, or memory queues in one process.
pub trait Transport {
    /// Typed receive end.
    type In<T: Sample>: RawInput<T>;
    /// Typed send end.
    type Out<T: Sample>: RawOutput<T>;
    /// Opens the receive end of `topic`.
    fn open_input<T: Sample>(&self, topic: &Topic<T>, role: Role) -> Result<Self::In<T>, NodeError>;
    /// Opens the send end of `topic`.
    fn open_output<T: Sample>(&self, topic: &Topic<T>) -> Result<Self::Out<T>, NodeError>;
}

/// A runtime's untyped view of one input.
pub trait InputPort {
    /// The topic.
    fn topic(&self) -> &'static str;
    /// The role it was declared with.
    fn role(&self) -> Role;
    /// True if a sample is held or queued.
    fn has_data(&self) -> bool;
    /// The header of the next sample, which is taken from the queue and held until a
    /// [`Io::recv`] or [`InputPort::discard`] (runtimes look at a barrier input's frame this way).
    fn peek(&mut self) -> Result<Option<Header>, NodeError>;
    /// Drops the held sample.
    fn discard(&mut self);
    /// Sequence gaps.
    fn gaps(&self) -> u64;
    /// Samples received.
    fn received(&self) -> u64;
    /// Counts one refused sample.
    fn count_rejected(&mut self);
    /// Samples refused so far (see [`Io::rejected`]).
    fn rejected(&self) -> u64;
    /// Takes the next sample as bytes.
    fn recv_bytes(&mut self, f: &mut dyn FnMut(&Header, &[u8])) -> Result<bool, NodeError>;
    /// For the typed access.
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

/// A runtime's untyped view of one output.
pub trait OutputPort {
    /// The topic.
    fn topic(&self) -> &'static str;
    /// Receivers connected now.
    fn subscribers(&self) -> usize;
    /// Publishes payload bytes.
    fn send_bytes(&mut self, frame: u64, origin_ns: Option<u64>, payload: &[u8]) -> Result<Header, NodeError>;
    /// For the typed access.
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

struct InPort<T: Sample, R: RawInput<T>> {
    topic: &'static str,
    role: Role,
    raw: R,
    held: Option<R::Msg>,
    rejected: u64,
    _t: PhantomData<fn() -> T>,
}

impl<T: Sample, R: RawInput<T>> InPort<T, R> {
    fn take(&mut self) -> Result<Option<R::Msg>, NodeError> {
        match self.held.take() {
            Some(m) => Ok(Some(m)),
            None => self.receive_checked(),
        }
    }

    /// The next queued sample that passes its checks; the others are dropped and counted.
    fn receive_checked(&mut self) -> Result<Option<R::Msg>, NodeError> {
        loop {
            match self.raw.receive()? {
                Some(m) if m.header().layout_version != LAYOUT_VERSION || m.payload().check().is_err() => self.rejected += 1,
                other => return Ok(other),
            }
        }
    }
}

impl<T: Sample, R: RawInput<T>> InputPort for InPort<T, R> {
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn role(&self) -> Role {
        self.role
    }
    fn has_data(&self) -> bool {
        self.held.is_some() || self.raw.has_data()
    }
    fn peek(&mut self) -> Result<Option<Header>, NodeError> {
        if self.held.is_none() {
            self.held = self.receive_checked()?;
        }
        Ok(self.held.as_ref().map(|m| *m.header()))
    }
    fn discard(&mut self) {
        self.held = None;
    }
    fn gaps(&self) -> u64 {
        self.raw.gaps()
    }
    fn received(&self) -> u64 {
        self.raw.received()
    }
    fn count_rejected(&mut self) {
        self.rejected += 1;
    }
    fn rejected(&self) -> u64 {
        self.rejected
    }
    fn recv_bytes(&mut self, f: &mut dyn FnMut(&Header, &[u8])) -> Result<bool, NodeError> {
        match self.take()? {
            Some(m) => {
                let payload = m.payload();
                f(m.header(), &bytemuck::bytes_of(payload)[..payload.used_bytes()]);
                Ok(true)
            }
            None => Ok(false),
        }
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

struct OutPort<T: Sample, R: RawOutput<T>> {
    topic: &'static str,
    raw: R,
    _t: PhantomData<fn() -> T>,
}

impl<T: Sample, R: RawOutput<T>> OutputPort for OutPort<T, R> {
    fn topic(&self) -> &'static str {
        self.topic
    }
    fn subscribers(&self) -> usize {
        self.raw.subscribers()
    }
    fn send_bytes(&mut self, frame: u64, origin_ns: Option<u64>, payload: &[u8]) -> Result<Header, NodeError> {
        if payload.len() > core::mem::size_of::<T>() {
            return Err(NodeError::port(self.topic, format!("payload of {} bytes is larger than {} ({} bytes)", payload.len(), T::TYPE_NAME, core::mem::size_of::<T>())));
        }
        self.raw.send_with(frame, origin_ns, &mut |slot| {
            bytemuck::bytes_of_mut(slot)[..payload.len()].copy_from_slice(payload);
            Ok(())
        })
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

struct OpenInput<'a, X: Transport>(&'a X, Role);
impl<X: Transport> TopicVisitor for OpenInput<'_, X> {
    type Output = Result<Box<dyn InputPort>, NodeError>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        let raw = self.0.open_input(topic, self.1)?;
        Ok(Box::new(InPort::<T, X::In<T>> { topic: topic.name, role: self.1, raw, held: None, rejected: 0, _t: PhantomData }))
    }
}

struct OpenOutput<'a, X: Transport>(&'a X);
impl<X: Transport> TopicVisitor for OpenOutput<'_, X> {
    type Output = Result<Box<dyn OutputPort>, NodeError>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> Self::Output {
        let raw = self.0.open_output(topic)?;
        Ok(Box::new(OutPort::<T, X::Out<T>> { topic: topic.name, raw, _t: PhantomData }))
    }
}

/// A node's ports opened on a transport: the [`Io`] a runtime hands the node.
pub struct Wired<X: Transport> {
    inputs: Vec<Box<dyn InputPort>>,
    outputs: Vec<Box<dyn OutputPort>>,
    last_sent: Option<u64>,
    _x: PhantomData<fn() -> X>,
}

impl<X: Transport> Wired<X> {
    /// Opens every declared port on `transport`, in declaration order.
    pub fn open(transport: &X, ports: &Ports) -> Result<Wired<X>, NodeError> {
        let unknown = |t: &str| NodeError::port(t, "no such topic in the contract");
        let mut inputs = Vec::new();
        for p in &ports.decl().inputs {
            let role = p.role.unwrap_or(Role::Wake);
            inputs.push(topics::visit(&p.topic, OpenInput(transport, role)).ok_or_else(|| unknown(&p.topic))??);
        }
        let mut outputs = Vec::new();
        for p in &ports.decl().outputs {
            outputs.push(topics::visit(&p.topic, OpenOutput(transport)).ok_or_else(|| unknown(&p.topic))??);
        }
        Ok(Wired { inputs, outputs, last_sent: None, _x: PhantomData })
    }

    /// The inputs, for the runtime.
    pub fn inputs_mut(&mut self) -> &mut [Box<dyn InputPort>] {
        &mut self.inputs
    }

    /// The inputs.
    pub fn inputs(&self) -> &[Box<dyn InputPort>] {
        &self.inputs
    }

    /// The outputs.
    pub fn outputs(&self) -> &[Box<dyn OutputPort>] {
        &self.outputs
    }

    /// The newest frame number published on any output so far.
    pub fn last_sent(&self) -> Option<u64> {
        self.last_sent
    }

    /// True if any input of `role` has a sample.
    pub fn any_ready(&self, role: Role) -> bool {
        self.inputs.iter().any(|p| p.role() == role && p.has_data())
    }

    fn typed_input<T: Sample>(&mut self, input: Input<T>) -> Result<&mut InPort<T, X::In<T>>, NodeError> {
        let port = self.inputs.get_mut(input.index()).ok_or_else(|| NodeError::logic(format!("input #{} is not declared", input.index())))?;
        let topic = port.topic();
        port.as_any_mut().downcast_mut().ok_or_else(|| NodeError::port(topic, format!("input #{} is not of type {}", input.index(), T::TYPE_NAME)))
    }

    fn input_port(&mut self, input: AnyInput) -> Result<&mut Box<dyn InputPort>, NodeError> {
        self.inputs.get_mut(input.0).ok_or_else(|| NodeError::logic(format!("input #{} is not declared", input.0)))
    }

    fn note_sent(&mut self, frame: u64) {
        self.last_sent = Some(self.last_sent.map_or(frame, |f| f.max(frame)));
    }
}

impl<X: Transport> Io for Wired<X> {
    type Msg<T: Sample> = <X::In<T> as RawInput<T>>::Msg;

    fn recv<T: Sample>(&mut self, input: Input<T>) -> Result<Option<Self::Msg<T>>, NodeError> {
        self.typed_input(input)?.take()
    }

    fn send_with<T: Sample>(&mut self, output: Output<T>, frame: u64, origin_ns: Option<u64>, write: impl FnOnce(&mut T) -> Result<(), NodeError>) -> Result<(), NodeError> {
        let port = self.outputs.get_mut(output.index()).ok_or_else(|| NodeError::logic(format!("output #{} is not declared", output.index())))?;
        let topic = port.topic();
        let port: &mut OutPort<T, X::Out<T>> = port.as_any_mut().downcast_mut().ok_or_else(|| NodeError::port(topic, format!("output #{} is not of type {}", output.index(), T::TYPE_NAME)))?;
        let mut write = Some(write);
        port.raw.send_with(frame, origin_ns, &mut |slot| (write.take().expect("written once"))(slot))?;
        self.note_sent(frame);
        Ok(())
    }

    fn peek(&mut self, input: AnyInput) -> Result<Option<Header>, NodeError> {
        self.input_port(input)?.peek()
    }

    fn discard(&mut self, input: AnyInput) -> Result<(), NodeError> {
        let port = self.input_port(input)?;
        if port.peek()?.is_some() {
            port.discard();
        }
        Ok(())
    }

    fn recv_bytes(&mut self, input: AnyInput, f: &mut dyn FnMut(&Header, &[u8])) -> Result<bool, NodeError> {
        let port = self.inputs.get_mut(input.0).ok_or_else(|| NodeError::logic(format!("input #{} is not declared", input.0)))?;
        port.recv_bytes(f)
    }

    fn send_bytes(&mut self, output: AnyOutput, frame: u64, origin_ns: Option<u64>, payload: &[u8]) -> Result<(), NodeError> {
        let port = self.outputs.get_mut(output.0).ok_or_else(|| NodeError::logic(format!("output #{} is not declared", output.0)))?;
        port.send_bytes(frame, origin_ns, payload)?;
        self.note_sent(frame);
        Ok(())
    }

    fn gaps(&self, input: AnyInput) -> u64 {
        self.inputs.get(input.0).map_or(0, |p| p.gaps())
    }

    fn received(&self, input: AnyInput) -> u64 {
        self.inputs.get(input.0).map_or(0, |p| p.received())
    }

    fn reject(&mut self, input: AnyInput) {
        if let Some(p) = self.inputs.get_mut(input.0) {
            p.count_rejected();
        }
    }

    fn rejected(&self, input: AnyInput) -> u64 {
        self.inputs.get(input.0).map_or(0, |p| p.rejected())
    }
}
