//! Test fixture: broken and hostile publishers.
//!
//! * `--wrap perception` / `--wrap passer` / `--wrap interceptor`: the real perception or
//!   learning agent (the same node, the same options as `rivals-perception` / `rivals-agent
//!   --role R`), as the sole writer of its topics, but after every real sample it also publishes
//!   garbage on the same outputs: NaN and infinite numbers, out-of-range enums, counts and state
//!   indices, the other agent's samples, and frame numbers from the far future and the past.
//!   Everything it adds is refusable: receivers that check their input lose nothing real.
//! * `--rogue`: a process that tries to become a second writer of single-writer topics of the
//!   run; the bus must refuse it. It prints what it was told and exits 0.

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, RunContext, RunnerArgs, Waiter, Wake, waitset};
use rivals_contract::{Agent, Command, Percept, topics};
use rivals_node::{Ended, Flow, Io, Kind, Node, NodeError, Output, Ports, Settings};
use rivals_nodes::{AgentNode, AgentOptions, PerceptionNode};
use rivals_policy::Policy;

#[derive(Parser)]
struct Args {
    /// The node to wrap: `perception`, `passer` or `interceptor`.
    #[arg(long)]
    wrap: Option<String>,
    /// Try to publish on the run's single-writer topics as a second writer.
    #[arg(long)]
    rogue: bool,
    #[command(flatten)]
    runner: RunnerArgs,
}

/// A node whose every step is followed by garbage on its percept and command outputs.
struct Garbling<N: Node> {
    inner: N,
    percepts: Vec<(Agent, Output<Percept>)>,
    commands: Vec<(Agent, Output<Command>)>,
    frame: u64,
    sent: u64,
}

impl<N: Node> Garbling<N> {
    fn new(inner: N) -> Self {
        let agents = [Agent::Passer, Agent::Interceptor];
        let percepts = agents.iter().filter_map(|a| inner.ports().output_of(&topics::percept(*a)).map(|o| (*a, o))).collect();
        let commands = agents.iter().filter_map(|a| inner.ports().output_of(&topics::command(*a)).map(|o| (*a, o))).collect();
        Garbling { inner, percepts, commands, frame: 0, sent: 0 }
    }

    /// The garbage percepts of `agent`, stamped with `frame` (`kind` picks which).
    fn bad_percept(agent: Agent, frame: u64, kind: u64) -> (u64, Percept) {
        let mut p = Percept { agent: agent as u8, ..Percept::default() };
        match kind % 6 {
            0 => p.features.ball_front_x = f32::NAN,
            1 => p.features.opponent_omni_angle = f32::INFINITY,
            2 => p.agent = 200,
            3 => p.agent = 1 - agent as u8,
            4 => (p.state_macro, p.state_primitive) = (u32::MAX - 1, 9_999_999),
            // The first frame again, long answered, with a plausible body.
            _ => return (0, p),
        }
        (frame, p)
    }

    /// The garbage commands of `agent` for `frame`.
    fn bad_command(agent: Agent, frame: u64, kind: u64) -> (u64, Command) {
        let valid = Command { agent: agent as u8, ..Command::default() };
        match kind % 7 {
            0 => (frame, Command { vx: f32::NAN, ..valid }),
            1 => (frame, Command { w: f32::INFINITY, vy: f32::NEG_INFINITY, ..valid }),
            2 => (frame, Command { agent: 7, ..valid }),
            3 => (frame, Command { n_modules: 200, ..valid }),
            4 => (frame, Command { is_macro: 9, ..valid }),
            // Frames no source has published.
            5 => (u64::MAX - kind, valid),
            _ => (1 << 60, Command { agent: 1 - agent as u8, ..valid }),
        }
    }
}

impl<N: Node> Node for Garbling<N> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn ports(&self) -> &Ports {
        self.inner.ports()
    }
    fn kind(&self) -> Kind {
        self.inner.kind()
    }
    fn start(&mut self, settings: &Settings) -> Result<(), NodeError> {
        self.inner.start(settings)
    }
    fn step<I: Io>(&mut self, io: &mut I) -> Result<Flow, NodeError> {
        let flow = self.inner.step(io)?;
        // Two pieces per output and step, after the real samples of the step.
        for _ in 0..2 {
            let kind = self.sent;
            for &(agent, out) in &self.percepts {
                if self.frame > 0 {
                    let (f, p) = Self::bad_percept(agent, self.frame, kind);
                    io.send(out, f, None, p)?;
                }
            }
            for &(agent, out) in &self.commands {
                let (f, c) = Self::bad_command(agent, self.frame, kind);
                io.send(out, f, None, c)?;
            }
            self.sent += 1;
        }
        self.frame += 1;
        Ok(flow)
    }
    fn stop<I: Io>(&mut self, io: &mut I, ended: Ended) -> Result<String, NodeError> {
        let summary = self.inner.stop(io, ended)?;
        Ok(format!("{summary}; hostile: {} rounds of garbage sent", self.sent))
    }
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.rogue {
        return rogue(&args.runner);
    }
    match args.wrap.as_deref() {
        Some("perception") => rivals_bus::runner::main(rivals_vision::SceneConfig::load(None).map(|c| Garbling::new(PerceptionNode::new(c))), &args.runner),
        Some("passer") => rivals_bus::run(Garbling::new(AgentNode::new(AgentOptions::new(Agent::Passer, Policy::Learn))), &args.runner),
        Some("interceptor") => rivals_bus::run(Garbling::new(AgentNode::new(AgentOptions::new(Agent::Interceptor, Policy::Learn))), &args.runner),
        other => {
            eprintln!("--wrap {other:?}: give perception, passer or interceptor (or --rogue)");
            ExitCode::from(2)
        }
    }
}

/// Waits until each topic it will try has delivered a sample (so its real writer exists), then
/// tries to publish there too.
fn rogue(runner: &RunnerArgs) -> ExitCode {
    if runner.ports {
        let mut ports = Ports::new();
        ports.input(&topics::COMMAND_PASSER);
        ports.input(&topics::PERCEPT_INTERCEPTOR);
        ports.input(&topics::TRIAL_EVENTS);
        println!("{}", ports.to_json());
        return ExitCode::SUCCESS;
    }
    let attempt = || -> Result<Vec<String>, rivals_bus::BusError> {
        let ctx = RunContext::from_env().map_err(|e| rivals_bus::BusError::new("run", e.to_string()))?;
        let bus = Bus::join(&ctx, "rogue")?;
        let commands = bus.subscriber(&topics::COMMAND_PASSER)?;
        let percepts = bus.subscriber(&topics::PERCEPT_INTERCEPTOR)?;
        let events = bus.subscriber(&topics::TRIAL_EVENTS)?;
        let ws = waitset()?;
        let waiter = Waiter::new(&ws, &[&commands, &percepts, &events])?;
        let mut seen = [false; 3];
        while seen.contains(&false) {
            seen[0] |= commands.try_recv()?.is_some();
            seen[1] |= percepts.try_recv()?.is_some();
            seen[2] |= events.try_recv()?.is_some();
            if seen.contains(&false) && waiter.wait(Duration::from_secs(60))? == Wake::Timeout {
                return Err(rivals_bus::BusError::new("rogue", "the run's writers sent nothing within 60 s"));
            }
        }
        let mut said = Vec::new();
        for result in [bus.publisher(&topics::COMMAND_PASSER).map(|_| ()), bus.publisher(&topics::PERCEPT_INTERCEPTOR).map(|_| ()), bus.publisher(&topics::TRIAL_EVENTS).map(|_| ())] {
            said.push(match result {
                Ok(()) => "accepted".to_string(),
                Err(e) => format!("refused: {e}"),
            });
        }
        Ok(said)
    };
    match attempt() {
        Ok(said) => {
            for line in said {
                println!("rogue: {line}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("rogue: {e}");
            ExitCode::FAILURE
        }
    }
}
