//! `rivals-perception`: turns each agent's front + omni camera frames of a frame into one
//! percept (continuous features, visibility flags, state indices of the paper's spaces).
//! Learners see the world only through these percepts.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use rivals_bus::{Bus, Publisher, Received, RunContext, Subscriber, Wake, Waiter, waitset};
use rivals_contract::*;
use rivals_vision::{Features, SceneConfig, to_percept};
use rivals_world::Robot;

#[derive(Parser, Debug)]
#[command(about = "Rivals perception")]
struct Args {
    /// Scene file (the camera models must match the simulator's or the real cameras').
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Print the topics this process publishes and subscribes to, then exit.
    #[arg(long)]
    ports: bool,
}

fn main() -> ExitCode {
    rivals_bus::init_logging();
    let args = Args::parse();
    if args.ports {
        for a in Agent::ALL {
            for c in CameraKind::ALL {
                println!("sub {}", topics::camera(a, c).name);
            }
            println!("pub {}", topics::percept(a).name);
        }
        println!("sub {}", topics::TRIAL_EVENTS.name);
        return ExitCode::SUCCESS;
    }
    rivals_bus::exit_code(run(&args))
}

/// One agent's pipeline: its two camera inputs and its percept output.
struct AgentPipe {
    agent: Agent,
    front: Subscriber<CameraFrame>,
    omni: Subscriber<CameraFrame>,
    out: Publisher<Percept>,
}

/// Frames of one agent waiting for their twin from the other camera.
#[derive(Default)]
struct Pending {
    front: Option<Received<CameraFrame>>,
    omni: Option<Received<CameraFrame>>,
}

impl AgentPipe {
    /// Takes what arrived; when front and omni of the same frame are both there, publishes
    /// the percept. Returns the number of percepts published.
    fn pump(&self, pending: &mut Pending, cfg: &SceneConfig) -> Result<u32, String> {
        let mut published = 0;
        loop {
            if pending.front.is_none() {
                pending.front = self.front.try_recv().map_err(|e| e.to_string())?;
            }
            if pending.omni.is_none() {
                pending.omni = self.omni.try_recv().map_err(|e| e.to_string())?;
            }
            let (Some(f), Some(o)) = (&pending.front, &pending.omni) else { return Ok(published) };
            let (kf, ko) = (f.user_header().frame, o.user_header().frame);
            if kf < ko {
                pending.front = None; // an older front frame without its omni twin: skip it
                continue;
            }
            if ko < kf {
                pending.omni = None;
                continue;
            }
            let (fp, op) = (f.payload(), o.payload());
            let expect = |fr: &CameraFrame, w: u16, h: u16, what: &str| {
                if fr.width != w || fr.height != h {
                    Err(format!("{what} frame is {}x{}, the scene's camera model says {w}x{h}", fr.width, fr.height))
                } else {
                    Ok(())
                }
            };
            expect(fp, cfg.cameras.front.width, cfg.cameras.front.height, self.front.topic())?;
            expect(op, cfg.cameras.omni.size, cfg.cameras.omni.size, self.omni.topic())?;
            let robot = if self.agent == Agent::Passer { Robot::Passer } else { Robot::Interceptor };
            let features = Features::from_images(robot, &cfg.cameras, fp.image(), op.image());
            let percept = to_percept(self.agent, fp.trial, fp.trial_frame, &features);
            let origin = f.user_header().origin_ns;
            self.out.send(kf, Some(origin), percept).map_err(|e| e.to_string())?;
            pending.front = None;
            pending.omni = None;
            published += 1;
        }
    }
}

fn run(args: &Args) -> Result<(), String> {
    let cfg = SceneConfig::load(args.scene.as_deref())?;
    let ctx = RunContext::from_env().map_err(|e| e.to_string())?;
    let bus = Bus::join(&ctx, "perception").map_err(|e| e.to_string())?;
    let mut pipes = Vec::new();
    for agent in Agent::ALL {
        let out = bus.publisher(&topics::percept(agent)).map_err(|e| e.to_string())?;
        pipes.push(AgentPipe {
            agent,
            front: bus.subscriber(&topics::camera(agent, CameraKind::Front)).map_err(|e| e.to_string())?,
            omni: bus.subscriber(&topics::camera(agent, CameraKind::Omni)).map_err(|e| e.to_string())?,
            out,
        });
    }
    let events = bus.subscriber(&topics::TRIAL_EVENTS).map_err(|e| e.to_string())?;
    for p in &pipes {
        bus.wait_for_subscribers(&p.out).map_err(|e| e.to_string())?;
    }
    let ws = waitset().map_err(|e| e.to_string())?;
    let waitables: Vec<&dyn rivals_bus::Waitable> = pipes.iter().flat_map(|p| [&p.front as &dyn rivals_bus::Waitable, &p.omni]).chain([&events as &dyn rivals_bus::Waitable]).collect();
    let waiter = Waiter::new(&ws, &waitables).map_err(|e| e.to_string())?;
    let mut pending: Vec<Pending> = pipes.iter().map(|_| Pending::default()).collect();
    let mut total = 0u64;
    let mut run_over = false;
    while !run_over {
        if waiter.wait(Duration::from_secs(3600)).map_err(|e| e.to_string())? == Wake::Stop {
            break;
        }
        for (p, waiting) in pipes.iter().zip(pending.iter_mut()) {
            total += p.pump(waiting, &cfg)? as u64;
        }
        while let Some(e) = events.try_recv().map_err(|e| e.to_string())? {
            run_over |= e.payload().kind == TrialEventKind::RunEnd as u8;
        }
    }
    let lost: u64 = pipes.iter().map(|p| p.front.gaps() + p.omni.gaps()).sum();
    println!("perception: {total} percepts published, {lost} camera frames lost");
    Ok(())
}
