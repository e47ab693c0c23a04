//! `rivals pub --run RUN TOPIC field=value ...`: publishes samples by hand (to drive a motors
//! process, to poke a node). Fields are set by name from the contract's layout, enums by name
//! (`agent=passer`), arrays as `[a, b]`; the rest is zero. A single-writer topic that a process
//! of the run's graph writes is refused without `--force` (and even then iceoryx2 refuses a
//! second writer while that process holds the topic).

use anyhow::{Context as _, anyhow, bail};
use std::process::ExitCode;
use std::time::Duration;

use rivals_bus::Bus;
use rivals_contract::layout::{Field, Scalar};
use rivals_contract::{Sample, Topic, TopicVisitor, topics};

/// `rivals pub` arguments.
#[derive(clap::Args, Debug)]
pub struct PubArgs {
    /// Run id, or `latest`.
    #[arg(long)]
    run: String,
    /// Service name, e.g. `command/passer`.
    topic: String,
    /// `field=value` settings (`vx=0.2`, `agent=passer`, `reliability=[1,2]`).
    fields: Vec<String>,
    /// Samples to publish.
    #[arg(long, default_value_t = 1)]
    count: u64,
    /// Samples per second when `--count` > 1.
    #[arg(long, default_value_t = 10.0)]
    rate: f64,
    /// Frame number of the first sample (then +1 per sample).
    #[arg(long, default_value_t = 0)]
    frame: u64,
    /// How long to stay after the last sample, ms: subscribers read a sample from its
    /// publisher's shared memory, which goes away with the publisher.
    #[arg(long, default_value_t = 500)]
    linger_ms: u64,
    /// Publish on a single-writer topic that a process of the run writes, and send samples
    /// that fail the contract's checks.
    #[arg(long)]
    force: bool,
}

/// Sets `name=value` in `bytes` (a sample of `type_name`) through its layout.
fn set_field(type_name: &str, fields: &[Field], bytes: &mut [u8], spec: &str) -> anyhow::Result<()> {
    let (name, value) = spec.split_once('=').ok_or_else(|| anyhow!("{spec:?}: expected field=value"))?;
    let (name, value) = (name.trim(), value.trim());
    let field = fields.iter().find(|f| f.name == name).ok_or_else(|| {
        let known: Vec<&str> = fields.iter().filter(|f| f.count > 0).map(|f| f.name.as_str()).collect();
        anyhow!("{type_name} has no field {name:?} (fields: {})", known.join(", "))
    })?;
    let values: Vec<&str> = match value.strip_prefix('[').and_then(|v| v.strip_suffix(']')) {
        Some(list) => list.split(',').map(str::trim).filter(|v| !v.is_empty()).collect(),
        None => vec![value],
    };
    if values.len() > field.count {
        bail!("field {name} holds {} values, {} given", field.count, values.len());
    }
    let names = rivals_contract::samples::field_enum(type_name, name);
    for (i, v) in values.iter().enumerate() {
        let at = field.offset + i * field.scalar.size();
        let by_name = names.and_then(|n| n.iter().find(|(_, text)| text == v)).map(|(code, _)| *code as u64);
        let slot = &mut bytes[at..at + field.scalar.size()];
        match field.scalar {
            Scalar::F32 => slot.copy_from_slice(&v.parse::<f32>().with_context(|| format!("field {name}: {v:?} is not a number"))?.to_le_bytes()),
            int => {
                let n = match by_name {
                    Some(n) => n,
                    None => v.parse::<u64>().map_err(|_| {
                        let choices = names.map(|n| format!(" (one of {})", n.iter().map(|(_, t)| *t).collect::<Vec<_>>().join(", "))).unwrap_or_default();
                        anyhow!("field {name}: {v:?} is not an unsigned integer{choices}")
                    })?,
                };
                let size = int.size();
                if size < 8 && n >> (8 * size) != 0 {
                    bail!("field {name}: {n} does not fit in {}", int.name());
                }
                slot.copy_from_slice(&n.to_le_bytes()[..size]);
            }
        }
    }
    Ok(())
}

struct Publish<'a> {
    bus: &'a Bus,
    args: &'a PubArgs,
}

impl TopicVisitor for Publish<'_> {
    type Output = anyhow::Result<u64>;
    fn visit<T: Sample>(self, topic: &Topic<T>) -> anyhow::Result<u64> {
        let fields = rivals_contract::layout::fields(T::TYPE_NAME).ok_or_else(|| anyhow!("{}: no layout", T::TYPE_NAME))?;
        let mut bytes = vec![0u8; core::mem::size_of::<T>()];
        for spec in &self.args.fields {
            set_field(T::TYPE_NAME, &fields, &mut bytes, spec)?;
        }
        let sample: T = bytemuck::pod_read_unaligned(&bytes);
        if let Err(e) = sample.check()
            && !self.args.force
        {
            bail!("{}: the sample fails the contract's checks ({e}); receivers would drop it (--force sends it anyway)", topic.name);
        }
        let publisher = self.bus.publisher(topic).map_err(|e| anyhow!("{e}"))?;
        let pause = Duration::from_secs_f64(1.0 / self.args.rate.max(0.001));
        for i in 0..self.args.count {
            publisher.send(self.args.frame + i, None, sample).map_err(|e| anyhow!("{e}"))?;
            if i + 1 < self.args.count {
                // A hand-driven publisher paces itself; nothing to wait on.
                std::thread::sleep(pause);
            }
        }
        std::thread::sleep(Duration::from_millis(self.args.linger_ms));
        Ok(self.args.count)
    }
}

/// Runs `rivals pub`.
pub fn main(args: PubArgs) -> ExitCode {
    match publish(&args) {
        Ok(n) => {
            println!("published {n} sample(s) on {}", args.topic);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn publish(args: &PubArgs) -> anyhow::Result<u64> {
    rivals_bus::quiet_iceoryx();
    let info = topics::find(&args.topic).ok_or_else(|| anyhow!("unknown service {:?} (known: {})", args.topic, topics::ALL_TOPICS.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")))?;
    let ctx = super::inspect::resolve(&args.run)?;
    if info.qos.single_writer() && !args.force {
        let manifest = ctx.run_dir().and_then(|d| rivals::run_dir::Manifest::read(&d).ok());
        let writer = manifest.as_ref().and_then(|m| m.processes.iter().find(|(_, p)| p.publishes.iter().any(|t| t == info.name)).map(|(name, _)| name.clone()));
        if let Some(w) = writer {
            bail!("{} has one writer per run, and process {w:?} of run {} writes it; --force publishes anyway (iceoryx2 still refuses while {w:?} holds it)", info.name, ctx.run_id());
        }
    }
    let bus = Bus::join(&ctx, &format!("pub-{}", std::process::id()))?;
    topics::visit(info.name, Publish { bus: &bus, args }).unwrap_or_else(|| Err(anyhow!("unknown service {:?}", args.topic)))
}
