//! `rivals log info|echo|export|plot FILE`: what a recording holds, decoded with the schemas it
//! carries. A truncated or corrupt file is read up to the damage, which is reported.

use anyhow::{Context as _, bail};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use rivals_recording::{ChannelInfo, GAP_TOPIC, Recording};

use rivals::plot::{Chart, Series, line_chart};
use rivals_node::stats::percentile;

/// `rivals log` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum LogCmd {
    /// Channels, message counts, duration, rates, gaps, and whether the file is complete.
    Info {
        /// The recording.
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Decoded samples of one service, one per line.
    Echo {
        /// The recording.
        file: PathBuf,
        /// Service name, e.g. `command/passer`.
        #[arg(long)]
        topic: String,
        /// At most this many samples.
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Every sample of every (or one) service as CSV files (one per service) or JSON lines.
    Export {
        /// The recording.
        file: PathBuf,
        /// `csv` (a directory of files), `json` (one file of JSON lines) or `foxglove` (an MCAP
        /// file Foxglove opens: JSON telemetry with JSON Schemas, camera frames as images).
        #[arg(long, default_value = "csv", value_parser = ["csv", "json", "foxglove"])]
        format: String,
        /// Output directory (csv) or file (json, foxglove).
        #[arg(long)]
        out: PathBuf,
        /// Only this service.
        #[arg(long)]
        topic: Option<String>,
    },
    /// PNG plots: success rates over trials, module reliabilities over time, latency per hop.
    Plot {
        /// The recording.
        file: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
}

fn open(file: &Path) -> anyhow::Result<Recording> {
    Ok(Recording::open(file)?)
}

fn damage_note(r: &Recording) -> String {
    match (&r.damage, &r.summary) {
        (Some(d), _) => format!("damaged or cut short: reading stopped at: {d}; everything before it was read"),
        (None, None) if !r.is_rivals() && !r.ended() => "cut short: the file ends without its footer (not a rivals recording); everything in it was read".into(),
        (None, None) if !r.is_rivals() => "complete MCAP file of another tool (not a rivals recording): its channels are listed; the recorder's checks (summary, sequence gaps) do not apply".into(),
        (None, None) => "cut short: the recorder did not finish the file (killed?); everything in it was read".into(),
        (None, Some(_)) => "complete".into(),
    }
}

/// Runs a `rivals log` subcommand.
pub fn main(cmd: LogCmd) -> ExitCode {
    let r = match cmd {
        LogCmd::Info { file, json } => info(&file, json),
        LogCmd::Echo { file, topic, limit } => echo(&file, &topic, limit),
        LogCmd::Export { file, format, out, topic } => export(&file, &format, &out, topic.as_deref()),
        LogCmd::Plot { file, out } => plot(&file, &out),
    };
    match r {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn info(file: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let mut r = open(file)?;
    let channels = r.scan(|_| {});
    let mut gaps: Vec<String> = Vec::new();
    let mut r2 = open(file)?;
    r2.scan(|m| {
        if m.channel.topic == GAP_TOPIC {
            gaps.push(String::from_utf8_lossy(m.data).to_string());
        }
    });
    let (first, last) = channels.values().fold((u64::MAX, 0), |(a, b), c| (a.min(c.first_ns), b.max(c.last_ns)));
    let duration = if last > first { (last - first) as f64 / 1e9 } else { 0.0 };
    let recorded_missing: u64 = r.summary.as_ref().map_or(0, |s| s.iter().filter(|(k, _)| k.starts_with("missing.")).map(|(_, v)| v.parse::<u64>().unwrap_or(0)).sum());
    if json {
        let chans: Vec<serde_json::Value> = channels
            .values()
            .map(|c| serde_json::json!({"topic": c.topic, "type": c.type_name, "messages": c.count, "bytes": c.bytes, "rate_hz": c.rate_hz(), "first_seq": c.first_seq, "last_seq": c.last_seq, "missing": c.missing}))
            .collect();
        let segments: Vec<String> = r.segments.iter().map(|s| s.path.display().to_string()).collect();
        let v = serde_json::json!({"file": file.display().to_string(), "segments": segments, "complete": r.complete(), "status": damage_note(&r), "duration_s": duration, "channels": chans, "gaps": gaps.len(), "summary": r.summary});
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        println!("{}: {}", file.display(), damage_note(&r));
        if r.segments.len() > 1 {
            println!("{} segments (the run was restarted), read as one:", r.segments.len());
            for seg in &r.segments {
                let name = seg.path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
                let state = match (&seg.damage, &seg.summary) {
                    (Some(d), _) => format!("cut short ({d})"),
                    (None, None) => "cut short (its recorder was killed)".into(),
                    (None, Some(_)) => "finished".into(),
                };
                println!("  {name}: {state}{}", seg.join.as_ref().map_or(String::new(), |j| format!("; {j}")));
            }
        }
        println!("duration {duration:.3} s, {} channels, {} messages", channels.len(), channels.values().map(|c| c.count).sum::<u64>());
        println!("{:<26} {:<24} {:>9} {:>11} {:>10} {:>8}", "topic", "type", "messages", "bytes", "rate Hz", "missing");
        for c in channels.values() {
            let missing = if c.is_rivals() { c.missing.to_string() } else { "-".into() };
            println!("{:<26} {:<24} {:>9} {:>11} {:>10.1} {:>8}", c.topic, c.type_name, c.count, c.bytes, c.rate_hz(), missing);
        }
        if gaps.is_empty() && recorded_missing == 0 {
            println!("gaps: none (every sequence number from the first recorded one is there)");
        } else {
            println!("gaps: {} reported by the recorder ({} samples lost):", gaps.len(), recorded_missing);
            for g in gaps.iter().take(20) {
                println!("  {g}");
            }
        }
    }
    Ok(if r.complete() { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

fn find_channel<'a>(channels: &'a BTreeMap<u16, ChannelInfo>, topic: &str) -> Option<&'a ChannelInfo> {
    channels.values().find(|c| c.topic == topic)
}

fn echo(file: &Path, topic: &str, limit: Option<usize>) -> anyhow::Result<ExitCode> {
    let mut r = open(file)?;
    let mut shown = 0usize;
    let mut failure = None;
    let channels = r.scan(|m| {
        if m.channel.topic != topic || limit.is_some_and(|l| shown >= l) || failure.is_some() {
            return;
        }
        match &m.channel.schema {
            Some(s) => match s.decode(m.data) {
                Ok(d) => println!("{}", d.to_line()),
                Err(e) => failure = Some(format!("{topic}: message {shown}: {e}")),
            },
            None => println!("{}", String::from_utf8_lossy(m.data)),
        }
        shown += 1;
    });
    if let Some(e) = failure {
        bail!(e);
    }
    if find_channel(&channels, topic).is_none() {
        let known: Vec<_> = channels.values().map(|c| c.topic.as_str()).collect();
        bail!("{}: no messages on {topic:?} (topics: {})", file.display(), known.join(", "));
    }
    if !r.complete() {
        eprintln!("note: {}", damage_note(&r));
    }
    Ok(ExitCode::SUCCESS)
}

fn export(file: &Path, format: &str, out: &Path, only: Option<&str>) -> anyhow::Result<ExitCode> {
    if format == "foxglove" {
        let n = super::foxglove::export(file, out)?;
        println!("wrote {n} messages to {} (open it in Foxglove)", out.display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut r = open(file)?;
    let mut files: BTreeMap<String, String> = BTreeMap::new();
    let mut json = String::new();
    let mut failure = None;
    r.scan(|m| {
        if only.is_some_and(|t| t != m.channel.topic) || failure.is_some() {
            return;
        }
        let Some(schema) = &m.channel.schema else { return };
        let d = match schema.decode(m.data) {
            Ok(d) => d,
            Err(e) => {
                failure = Some(format!("{}: {e}", m.channel.topic));
                return;
            }
        };
        if format == "csv" {
            let text = files.entry(m.channel.topic.clone()).or_insert_with(|| format!("log_time_ns,{}\n", d.csv_header()));
            let _ = writeln!(text, "{},{}", m.log_time, d.csv_row());
        } else {
            let mut v = d.to_json();
            v["topic"] = serde_json::json!(m.channel.topic);
            v["log_time_ns"] = serde_json::json!(m.log_time);
            let _ = writeln!(json, "{v}");
        }
    });
    if let Some(e) = failure {
        bail!(e);
    }
    if format == "csv" {
        std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
        for (topic, text) in &files {
            let path = out.join(format!("{}.csv", topic.replace('/', "_")));
            std::fs::write(&path, text).with_context(|| path.display().to_string())?;
        }
        println!("wrote {} CSV files to {}", files.len(), out.display());
    } else {
        std::fs::write(out, &json).with_context(|| out.display().to_string())?;
        println!("wrote {} JSON lines to {}", json.lines().count(), out.display());
    }
    if !r.complete() {
        eprintln!("note: {}", damage_note(&r));
    }
    Ok(ExitCode::SUCCESS)
}

fn plot(file: &Path, out: &Path) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
    let mut r = open(file)?;
    let mut outcomes: Vec<(f64, u8)> = Vec::new();
    // Reliabilities by frame, placed on a trial axis afterwards from the trial events.
    let mut reliability: BTreeMap<String, Vec<Vec<(u64, f64)>>> = BTreeMap::new();
    let mut starts: Vec<(u64, f64)> = Vec::new();
    let mut hops: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let mut last_frame = 0u64;
    r.scan(|m| {
        let Some(schema) = &m.channel.schema else { return };
        let Ok(d) = schema.decode(m.data) else { return };
        let frame = d.get_u64("frame").unwrap_or(0);
        last_frame = last_frame.max(frame);
        let (publish, origin) = (d.get_u64("publish_ns").unwrap_or(0), d.get_u64("origin_ns").unwrap_or(0));
        let hop_us = publish.saturating_sub(origin) as f64 / 1e3;
        match m.channel.type_name.as_str() {
            "rivals/TrialEvent/v1" if d.get("kind") == Some(1.0) => outcomes.push((d.get("trial").unwrap_or(0.0), d.get("outcome").unwrap_or(0.0) as u8)),
            "rivals/TrialEvent/v1" if d.get("kind") == Some(0.0) => starts.push((frame, d.get("trial").unwrap_or(0.0))),
            "rivals/Command/v1" => {
                hops.entry("camera -> command").or_default().push(hop_us);
                let n = d.get("n_modules").unwrap_or(0.0) as usize;
                if let Some((_, rel)) = d.fields.iter().find(|(name, _)| name == "reliability") {
                    let lines = reliability.entry(m.channel.topic.clone()).or_default();
                    lines.resize(n.max(lines.len()), Vec::new());
                    for (i, g) in rel.iter().take(n).enumerate() {
                        lines[i].push((frame, g.as_f64()));
                    }
                }
            }
            "rivals/Percept/v1" => hops.entry("camera -> percept").or_default().push(hop_us),
            _ => {}
        }
    });
    starts.sort_by_key(|s| s.0);
    // A frame's place in trial time: its trial, plus how far into it (trial k spans k-1..k).
    let trial_time = |frame: u64| -> f64 {
        let i = starts.partition_point(|s| s.0 <= frame);
        if i == 0 {
            return 0.0;
        }
        let (start, trial) = starts[i - 1];
        let end = starts.get(i).map_or(last_frame + 1, |s| s.0).max(start + 1);
        trial - 1.0 + (frame - start) as f64 / (end - start) as f64
    };
    let mut made = Vec::new();
    if !outcomes.is_empty() {
        let window = 50usize;
        let rate = |k: usize, what: u8| {
            let s = &outcomes[k.saturating_sub(window - 1)..=k];
            s.iter().filter(|o| o.1 == what).count() as f64 / s.len() as f64
        };
        let series: Vec<Series> =
            [("passer", 1u8), ("interceptor", 2), ("draw", 3)].iter().map(|(l, w)| Series::line(*l, (0..outcomes.len()).map(|k| (outcomes[k].0, rate(k, *w))).collect())).collect();
        let path = out.join("success_rates.png");
        line_chart(
            &path,
            &Chart {
                title: "Success rates over the last 50 trials (fewer at the start)",
                x_label: "trial",
                y_label: "success rate",
                y_range: Some((0.0, 1.0)),
                markers: Vec::new(),
                band_legend: None,
            },
            &series,
        )?;
        made.push(path);
    }
    for (topic, lines) in &reliability {
        if lines.is_empty() {
            continue;
        }
        let series: Vec<Series> = lines.iter().enumerate().map(|(i, l)| Series::line(format!("LM{i}"), l.iter().map(|&(f, g)| (trial_time(f), g)).collect())).collect();
        let path = out.join(format!("reliability_{}.png", topic.replace('/', "_")));
        let title = format!("{topic}: reliability of each learning module while it acts");
        let x_label = if starts.is_empty() { "trial (no trial events recorded: all at 0)" } else { "trial (with the time into it)" };
        line_chart(&path, &Chart { title: &title, x_label, y_label: "module reliability (log g)", y_range: None, markers: Vec::new(), band_legend: None }, &series)?;
        made.push(path);
    }
    if !hops.is_empty() {
        let mut text = String::from("hop,p50_us,p99_us,max_us,samples\n");
        for (hop, v) in hops.iter_mut() {
            v.sort_by(f64::total_cmp);
            let at = |q| percentile(v, q).unwrap_or(f64::NAN);
            let (p50, p99, max) = (at(0.5), at(0.99), at(1.0));
            let _ = writeln!(text, "{hop},{p50:.1},{p99:.1},{max:.1},{}", v.len());
        }
        let path = out.join("latency.csv");
        std::fs::write(&path, &text).with_context(|| path.display().to_string())?;
        print!("{text}");
        // Latency distributions: sorted values per hop (a CDF).
        let series: Vec<Series> = hops.iter().map(|(hop, v)| Series::line(*hop, v.iter().enumerate().map(|(i, x)| (100.0 * i as f64 / v.len().max(1) as f64, *x)).collect())).collect();
        let path = out.join("latency.png");
        line_chart(
            &path,
            &Chart {
                title: "Latency from the camera frame's publish time, per hop (sorted)",
                x_label: "percentile of the samples",
                y_label: "latency (microseconds)",
                y_range: None,
                markers: Vec::new(),
                band_legend: None,
            },
            &series,
        )?;
        made.push(path);
    }
    if made.is_empty() {
        anyhow::bail!(
            "nothing to plot: {} holds none of the rivals channels this plots (trial events, commands, percepts){}",
            file.display(),
            if r.is_rivals() { "" } else { "; it is not a rivals recording" }
        );
    }
    for p in &made {
        println!("wrote {}", p.display());
    }
    if !r.complete() {
        eprintln!("note: {}", damage_note(&r));
    }
    Ok(ExitCode::SUCCESS)
}
