//! A node's ports, declared as data: the one declaration that the runtimes open, the launcher
//! checks the graph with (`--ports` prints it as JSON), and typed handles index into.

use core::marker::PhantomData;

use rivals_contract::{Sample, Topic, topics};
use serde::{Deserialize, Serialize};

use crate::NodeError;

/// What an input is to the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// A sample wakes the node.
    Wake,
    /// Read when the node steps, but its arrival does not wake it (a recorder's camera frames).
    Passive,
    /// A source's lockstep input: the next frame waits until it delivered the current one; in
    /// realtime a late one is a deadline miss. Frame-to-input latency is measured on it.
    Barrier,
}

/// One declared port.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PortDecl {
    /// Service name.
    pub topic: String,
    /// Versioned payload type name.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Inputs: how the runtime treats it (absent for outputs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub role: Option<Role>,
    /// Inputs: the graph may leave it unfed (a recorder's "every service": a service nobody
    /// in this graph publishes is simply not recorded).
    #[serde(default, skip_serializing_if = "is_false")]
    pub optional: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// The ports of a node, as `--ports` prints them and the launcher reads them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PortsDecl {
    /// Inputs in declaration order.
    pub inputs: Vec<PortDecl>,
    /// Outputs in declaration order.
    pub outputs: Vec<PortDecl>,
}

impl PortsDecl {
    /// Parses `--ports` output.
    pub fn from_json(text: &str) -> Result<PortsDecl, serde_json::Error> {
        serde_json::from_str(text)
    }
}

/// A typed input handle: an index into its node's [`Ports`].
#[derive(Debug)]
pub struct Input<T> {
    index: usize,
    _t: PhantomData<fn() -> T>,
}
impl<T> Clone for Input<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Input<T> {}
impl<T> Input<T> {
    /// The handle of input `index` (a [`crate::chain::Chain`] translating its nodes' handles).
    pub(crate) fn at(index: usize) -> Input<T> {
        Input { index, _t: PhantomData }
    }

    /// Position among the node's inputs.
    pub fn index(self) -> usize {
        self.index
    }
    /// The untyped handle.
    pub fn any(self) -> AnyInput {
        AnyInput(self.index)
    }
}

/// A typed output handle: an index into its node's [`Ports`].
#[derive(Debug)]
pub struct Output<T> {
    index: usize,
    _t: PhantomData<fn() -> T>,
}
impl<T> Clone for Output<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Output<T> {}
impl<T> Output<T> {
    /// The handle of output `index` (a [`crate::chain::Chain`] translating its nodes' handles).
    pub(crate) fn at(index: usize) -> Output<T> {
        Output { index, _t: PhantomData }
    }

    /// Position among the node's outputs.
    pub fn index(self) -> usize {
        self.index
    }
    /// The untyped handle.
    pub fn any(self) -> AnyOutput {
        AnyOutput(self.index)
    }
}

/// An untyped input handle (byte-level nodes: recorder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AnyInput(pub usize);

/// An untyped output handle (byte-level nodes: replay).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AnyOutput(pub usize);

/// The declaration a node builds when it is constructed.
#[derive(Debug, Clone, Default)]
pub struct Ports {
    decl: PortsDecl,
}

impl Ports {
    /// No ports yet.
    pub fn new() -> Ports {
        Ports::default()
    }

    fn add_input(&mut self, topic: &str, type_name: &str, role: Role) -> usize {
        self.decl.inputs.push(PortDecl { topic: topic.to_string(), type_name: type_name.to_string(), role: Some(role), optional: false });
        self.decl.inputs.len() - 1
    }

    fn add_output(&mut self, topic: &str, type_name: &str) -> usize {
        self.decl.outputs.push(PortDecl { topic: topic.to_string(), type_name: type_name.to_string(), role: None, optional: false });
        self.decl.outputs.len() - 1
    }

    /// Appends a copy of another node's input `decl` with `role`; returns its index.
    pub(crate) fn push_input(&mut self, decl: &PortDecl, role: Role) -> usize {
        self.decl.inputs.push(PortDecl { role: Some(role), ..decl.clone() });
        self.decl.inputs.len() - 1
    }

    /// Appends a copy of another node's output `decl`, or finds the output already declared on
    /// its topic (a process opens each of its topics once); returns its index.
    pub(crate) fn push_output(&mut self, decl: &PortDecl) -> usize {
        match self.decl.outputs.iter().position(|o| o.topic == decl.topic && o.type_name == decl.type_name) {
            Some(index) => index,
            None => self.add_output(&decl.topic, &decl.type_name),
        }
    }

    /// An input whose samples wake the node.
    pub fn input<T: Sample>(&mut self, topic: &Topic<T>) -> Input<T> {
        self.input_with(topic, Role::Wake)
    }

    /// A source's lockstep input (see [`Role::Barrier`]).
    pub fn barrier<T: Sample>(&mut self, topic: &Topic<T>) -> Input<T> {
        self.input_with(topic, Role::Barrier)
    }

    /// An input with an explicit role.
    pub fn input_with<T: Sample>(&mut self, topic: &Topic<T>, role: Role) -> Input<T> {
        Input { index: self.add_input(topic.name, T::TYPE_NAME, role), _t: PhantomData }
    }

    /// An output.
    pub fn output<T: Sample>(&mut self, topic: &Topic<T>) -> Output<T> {
        Output { index: self.add_output(topic.name, T::TYPE_NAME), _t: PhantomData }
    }

    /// An input on a contract topic chosen by name at run time.
    pub fn input_named(&mut self, name: &str, role: Role) -> Result<AnyInput, NodeError> {
        let info = topics::find(name).ok_or_else(|| unknown(name))?;
        Ok(AnyInput(self.add_input(info.name, info.type_name, role)))
    }

    /// Marks an input as one the graph may leave unfed (see [`PortDecl::optional`]).
    pub fn optional(&mut self, input: AnyInput) {
        if let Some(p) = self.decl.inputs.get_mut(input.0) {
            p.optional = true;
        }
    }

    /// An output on a contract topic chosen by name at run time.
    pub fn output_named(&mut self, name: &str) -> Result<AnyOutput, NodeError> {
        let info = topics::find(name).ok_or_else(|| unknown(name))?;
        Ok(AnyOutput(self.add_output(info.name, info.type_name)))
    }

    /// The output already declared on `topic`, if any (a wrapper node reuses its inner node's
    /// outputs: a process opens each of its topics once).
    pub fn output_of<T: Sample>(&self, topic: &Topic<T>) -> Option<Output<T>> {
        self.decl.outputs.iter().position(|o| o.topic == topic.name && o.type_name == T::TYPE_NAME).map(|index| Output { index, _t: PhantomData })
    }

    /// The declaration.
    pub fn decl(&self) -> &PortsDecl {
        &self.decl
    }

    /// The declaration as JSON (what `--ports` prints).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.decl).expect("ports serialise")
    }
}

fn unknown(name: &str) -> NodeError {
    let known: Vec<&str> = topics::ALL_TOPICS.iter().map(|t| t.name).collect();
    NodeError::port(name, format!("no such topic in the contract (known: {})", known.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rivals_contract::topics::{COMMAND_PASSER, PERCEPT_PASSER};

    #[test]
    fn ports_round_trip_through_json() {
        let mut p = Ports::new();
        let i = p.input(&PERCEPT_PASSER);
        let o = p.output(&COMMAND_PASSER);
        let b = p.barrier(&COMMAND_PASSER);
        assert_eq!((i.index(), o.index(), b.index()), (0, 0, 1));
        let back = PortsDecl::from_json(&p.to_json()).unwrap();
        assert_eq!(&back, p.decl());
        assert_eq!(back.inputs[1].role, Some(Role::Barrier));
        assert_eq!(back.outputs[0].type_name, "rivals/Command/v1");
        assert!(p.input_named("nope", Role::Wake).unwrap_err().to_string().contains("no such topic"));
    }
}
