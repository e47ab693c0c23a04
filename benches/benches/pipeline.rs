//! The whole system's speed: the lockstep multi-process run (sim, perception, two learning
//! agents over iceoryx2, through `rivals launch`) against the same pipeline called in one
//! process with no IPC (the floor), on the same trials; then a realtime run at 30 Hz with
//! learning on: deadline misses and frame-to-command latency.
//!
//! `cargo build --release && cargo bench -p rivals-benches --bench pipeline`
//! Environment: `PIPELINE_TRIALS` (default 1500, the main job), `PIPELINE_ROUNDS` (default 3:
//! floor and multi-process alternate, medians are compared; this machine's run-to-run noise is
//! about +-10 %), `PIPELINE_MODEL_FRAMES` (default 100000; 0 skips the hand-off model, the
//! operating system's floor for the graph, run after the rounds: [`rivals_benches::handoff`]),
//! `PIPELINE_LAYOUTS` (default `sim.toml,lanes.toml`: the launch files of the same run each
//! round runs after the floor; `lanes.toml` is the main job with each robot's lane in one
//! process), `PIPELINE_COMMAND_DELAYS` (default `0,1,2`: the rounds are run at each `run.command_delay`,
//! the main job's 0, then 1 and 2, where the sim draws ahead while perception and the agents are
//! on the frames before), `REALTIME_FRAMES` (default 10000; 0 skips the realtime run, which takes frames / 30
//! seconds), `REALTIME_FLOOR_TICKS` (default 300: the idle-core wake-up floor printed before
//! it, 10 s), `REALTIME_FILES` (default `record.toml,record-lanes.toml`: the main job with the
//! recorder in the six-process and in the lanes layout, each run in turn), `REALTIME_LAYOUTS`
//! (default: each launch file as it is; layouts separated by `|`,
//! each a `;`-separated list of `--set` overrides, e.g.
//! `|process.render-passer.cpus=[0];process.perception-passer.cpus=[0];process.passer.cpus=[0]`
//! against the file's own lanes) and `REALTIME_ROUNDS` (default 1: rounds of the layouts in turn).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rivals_benches::{Steal, env_list, env_or, handoff, helper, launch_command, mean_interval, median};
use rivals_contract::Agent;
use rivals_node::local::StepTime;
use rivals_nodes::Pipeline;
use rivals_policy::{ActionSet, Brain, Policy, agent_seed, fresh_learner};
use rivals_vision::SceneConfig;

/// In-process: (frames, seconds, each node's step time).
fn floor(trials: u32, seed: u64, command_delay: u32) -> (u64, f64, Vec<(String, StepTime)>) {
    let brain = |agent| {
        let s = agent_seed(seed, agent);
        Brain::new(agent, Policy::Learn, Some(fresh_learner(agent, ActionSet::Macro, 2, 60, s).expect("learner")), s).expect("brain")
    };
    let mut p = Pipeline::with_command_delay(SceneConfig::default(), seed, trials, command_delay, brain(Agent::Passer), brain(Agent::Interceptor)).expect("pipeline");
    let start = Instant::now();
    for _ in 0..trials {
        p.run_trial().expect("trial");
    }
    (p.frames(), start.elapsed().as_secs_f64(), p.step_times())
}

/// The floor's compute per stage: each node's mean step and its share of a frame.
fn floor_breakdown(times: &[(String, StepTime)], frames: u64, seconds: f64) -> Vec<String> {
    let frame_us = 1e6 * seconds / frames.max(1) as f64;
    let mut lines: Vec<String> = times
        .iter()
        .map(|(name, t)| {
            let per_frame = 1e6 * t.total.as_secs_f64() / frames.max(1) as f64;
            format!("{name:<12} steps {:>6.1} us each, {per_frame:>5.1} us per frame ({:>4.1} %)", 1e6 * t.per_step().as_secs_f64(), 100.0 * per_frame / frame_us)
        })
        .collect();
    let stepped: f64 = times.iter().map(|(_, t)| t.total.as_secs_f64()).sum();
    lines.push(format!("{:<12} {frame_us:.1} us per frame, of which {:.1} us outside the steps (the graph's hand-offs in memory)", "frame", 1e6 * (seconds - stepped).max(0.0) / frames.max(1) as f64));
    lines
}

/// One process of a multi-process run: its mean step time per frame of the run and its line of
/// the breakdown.
struct ProcessTime {
    name: String,
    step_us_per_frame: f64,
    line: String,
}

/// Where each process's wall time went in a run (`stats/<process>.toml`): its steps (and per
/// frame of the run, to set against the floor's), its waits, the rest, and its wake-up latency.
fn breakdown(run: &Path) -> Vec<ProcessTime> {
    // Every process that wrote a report, the sim first, the others by name.
    let mut processes: Vec<String> =
        std::fs::read_dir(run.join("stats")).map(|dir| dir.filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".toml").map(str::to_string)).collect()).unwrap_or_default();
    processes.sort_by_key(|p| (p != "sim", p.clone()));
    let reports: Vec<(String, rivals_node::stats::NodeReport)> = processes
        .into_iter()
        .filter_map(|process| {
            let text = std::fs::read_to_string(rivals_node::stats::NodeReport::path(run, &process)).ok()?;
            let report = toml::from_str(&text).ok()?;
            Some((process, report))
        })
        .collect();
    // The source's frames: a reactive node publishes no frame numbers of its own.
    let frames = reports.iter().map(|(_, r)| r.frames_published).max().unwrap_or(0);
    let mut lines = Vec::new();
    for (process, r) in reports {
        let (Some(t), wake) = (r.time, r.wake) else { continue };
        let other = (r.wall_s - t.step_s - t.wait_s).max(0.0);
        let pct = |x: f64| 100.0 * x / r.wall_s.max(1e-9);
        let wake = wake.map_or("-".to_string(), |w| format!("p50 {:.0} us, p99 {:.0} us", w.p50_us, w.p99_us));
        let line = format!(
            "{process:<22} steps {:>7.1} s ({:>4.1} %, {:>6.1} us each, {:>5.1} us per frame)  waits {:>6.1} s ({:>4.1} %)  other {:>5.1} s  wake-up {wake}",
            t.step_s,
            pct(t.step_s),
            1e6 * t.step_s / t.steps.max(1) as f64,
            1e6 * t.step_s / frames.max(1) as f64,
            t.wait_s,
            pct(t.wait_s),
            other
        );
        lines.push(ProcessTime { step_us_per_frame: 1e6 * t.step_s / frames.max(1) as f64, name: process, line });
    }
    lines
}

/// The CPU `launch/sim.toml` pins each of its processes to (those pinned to exactly one).
fn main_job_cpus() -> Vec<(String, usize)> {
    let file = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml"));
    let plan = rivals::launch_file::load(file, &[]).expect("launch/sim.toml");
    plan.processes.iter().filter(|p| p.spec.cpus.len() == 1).map(|p| (p.spec.name.get_ref().clone(), p.spec.cpus[0])).collect()
}

/// The main job's graph as a [`handoff::Model`]: its six processes on `cpus` (from
/// [`main_job_cpus`]), each stage spinning for `step_us(process)` per frame. The sim waits for
/// both commands of the frame it published last, then publishes the ground truth (the passer's
/// renderer starts on it) and draws the interceptor's cameras (its perception starts on them).
/// The sim's whole step is put after its ground truth, which favours the model: the world step
/// really comes before it.
fn handoff_model(cpus: &[(String, usize)], command_delay: u32, step_us: impl Fn(&str) -> f64) -> handoff::Model {
    let cpu = |name: &str| cpus.iter().find(|(n, _)| n == name).map(|&(_, c)| c);
    let stage = |name: &str, inputs: Vec<(usize, u64)>, us: f64| handoff::Stage { name: name.to_string(), inputs, work: Duration::from_secs_f64(us.max(0.0) / 1e6) };
    // Stage indices: 0-1 the sim, 2-4 the passer's lane, 5-6 the interceptor's. The sim's next
    // frame waits for the commands of the frame it published last, or of older ones with a delay.
    let lag = 1 + u64::from(command_delay);
    let stages = vec![
        stage("sim: ground truth", vec![(4, lag), (6, lag)], 0.0),
        stage("sim", vec![], step_us("sim")),
        stage("render-passer", vec![(0, 0)], step_us("render-passer")),
        stage("perception-passer", vec![(2, 0)], step_us("perception-passer")),
        stage("passer", vec![(3, 0)], step_us("passer")),
        stage("perception-interceptor", vec![(1, 0)], step_us("perception-interceptor")),
        stage("interceptor", vec![(5, 0)], step_us("interceptor")),
    ];
    let processes = [("sim", vec![0, 1]), ("render-passer", vec![2]), ("perception-passer", vec![3]), ("passer", vec![4]), ("perception-interceptor", vec![5]), ("interceptor", vec![6])]
        .into_iter()
        .map(|(name, stages)| handoff::Process { stages, cpu: cpu(name) })
        .collect();
    handoff::Model { stages, processes }
}

/// The floor's step time per frame of the node a main-job process runs (one perception node
/// serves both agents in one process: each agent's process gets half).
fn floor_step_us(times: &[(String, StepTime)], frames: u64, process: &str) -> f64 {
    let node = match process {
        "render-passer" => "render",
        p if p.starts_with("perception") => "perception",
        p => p,
    };
    let share = if node == "perception" { 2.0 } else { 1.0 };
    times.iter().find(|(n, _)| n == node).map_or(0.0, |(_, t)| 1e6 * t.total.as_secs_f64() / frames.max(1) as f64 / share)
}

/// Runs `file` (in `launch/`) through the launcher; with `hz_topic`, `rivals hz` watches that
/// service live for the whole run. Returns the sim's final line, the wall time and the
/// per-process breakdown (and prints the watcher's last line).
fn launch_file(runs: &Path, file: &str, sets: &[&str], hz_topic: Option<&str>) -> (String, f64, Vec<ProcessTime>) {
    let rivals = helper("rivals");
    let file = format!("{}/../launch/{file}", env!("CARGO_MANIFEST_DIR"));
    let (mut cmd, id) = launch_command(runs, &file, sets);
    cmd.stdout(Stdio::null()).stderr(Stdio::piped());
    let start = Instant::now();
    let mut child = cmd.spawn().expect("run rivals");
    let watcher = hz_topic.map(|topic| watch_hz(&rivals, &id, topic, &mut child));
    let out = child.wait_with_output().expect("run rivals");
    let wall = start.elapsed().as_secs_f64();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    if let Some(w) = watcher {
        let text = String::from_utf8_lossy(&w.wait_with_output().expect("rivals hz").stdout).to_string();
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        println!("  [rivals hz] {} lines, the last: {}", lines.len(), lines.last().unwrap_or(&"(none)"));
    }
    let log = std::fs::read_to_string(runs.join(&id).join("logs").join("sim.log")).expect("sim log");
    let line = log.lines().rev().find(|l| l.contains("sim: ")).expect("sim summary line").to_string();
    (line, wall, breakdown(&runs.join(&id)))
}

/// Starts `rivals hz` on `topic` of run `id` once the run is live (it refuses a run that is not
/// up yet: retried every 100 ms while the launcher runs, for up to 30 s).
fn watch_hz(rivals: &Path, id: &str, topic: &str, launcher: &mut Child) -> Child {
    let start = Instant::now();
    loop {
        let mut hz = Command::new(rivals).args(["hz", "--run", id, topic, "--seconds", "100000"]).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("start rivals hz");
        // A watcher still running after 100 ms has attached; one that ended had no run to attach to.
        std::thread::sleep(Duration::from_millis(100));
        if hz.try_wait().expect("rivals hz").is_none() {
            return hz;
        }
        assert!(launcher.try_wait().expect("launcher").is_none(), "the run ended before rivals hz could attach");
        assert!(start.elapsed() < Duration::from_secs(30), "rivals hz could not attach to run {id} within 30 s");
    }
}

/// `frames` and `frames/s` of a sim line.
fn sim_fps(line: &str) -> (u64, f64) {
    let frames = line.split(" frames in").next().and_then(|s| s.rsplit(' ').next()).and_then(|v| v.parse().ok()).unwrap_or(0);
    let fps = line.split('(').nth(1).and_then(|s| s.split(' ').next()).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    (frames, fps)
}

/// Floor and multi-process rounds alternated at one command delay (`run.command_delay`): each
/// round runs the floor, then each of `layouts` (launch files of the same run); their medians and
/// ratios, the hand-off model of the main job's graph and the breakdowns.
fn lockstep(runs: &Path, trials: u32, rounds: usize, model_frames: u64, delay: u32, layouts: &[&str]) {
    let mut floors = Vec::new();
    let mut multis: Vec<Vec<f64>> = vec![Vec::new(); layouts.len()];
    let mut last: Vec<(String, Vec<ProcessTime>)> = layouts.iter().map(|_| (String::new(), Vec::new())).collect();
    let mut last_floor = Vec::new();
    let mut last_floor_times = (Vec::new(), 0);
    let what = if delay == 0 { "commands act on the next frame".to_string() } else { format!("commands act {delay} frame(s) later, so the sim draws ahead of perception and the agents") };
    println!("lockstep, run.command_delay = {delay} ({what}):");
    for round in 1..=rounds {
        let floor_steal = Steal::start();
        let (floor_frames, floor_s, floor_times) = floor(trials, 1, delay);
        let floor_steal = floor_steal.label();
        let floor_fps = floor_frames as f64 / floor_s;
        let mut line = format!("  round {round}: one process, no IPC (floor) {floor_fps:.0} frames/s ({floor_s:.1} s, {floor_steal})");
        for (i, layout) in layouts.iter().enumerate() {
            let mp_steal = Steal::start();
            let (sim_line, wall, breakdown) = launch_file(runs, layout, &[&format!("run.trials={trials}"), &format!("run.command_delay={delay}")], None);
            let mp_steal = mp_steal.label();
            let (mp_frames, mp_fps) = sim_fps(&sim_line);
            assert_eq!(mp_frames, floor_frames, "{layout} and the floor ran the same trials (the runs are identical)");
            line.push_str(&format!("; {layout} {mp_fps:.0} frames/s, launcher wall {wall:.1} s ({mp_steal})"));
            multis[i].push(mp_fps);
            last[i] = (sim_line, breakdown);
        }
        println!("{line}; {floor_frames} frames");
        floors.push(floor_fps);
        last_floor = floor_breakdown(&floor_times, floor_frames, floor_s);
        last_floor_times = (floor_times, floor_frames);
    }
    let f = median(&floors);
    for (layout, fps) in layouts.iter().zip(&multis) {
        let m = median(fps);
        // Each round's run against the floor just before it: the host's speed drifts between
        // rounds by more than the ratio's distance to the goal.
        let paired: Vec<f64> = fps.iter().zip(&floors).map(|(m, f)| m / f).collect();
        let (mean, half) = mean_interval(&paired);
        let interval = half.map_or(String::new(), |h| format!(" (each round against its floor: mean {mean:.2} +- {h:.2}, 95 % t-interval over {} rounds)", paired.len()));
        println!("  medians: floor {f:.0} frames/s, multi-process ({layout}) {m:.0} frames/s; ratio {:.2}{interval}   goal >= 1.0", m / f);
    }
    let main_job = layouts.iter().position(|l| *l == "sim.toml");
    if let (true, Some(i)) = (model_frames > 0, main_job) {
        // After the rounds, so its processes come and go apart from the runs it is set against.
        let m = median(&multis[i]);
        let (times, frames) = &last_floor_times;
        let cpus = main_job_cpus();
        let floor_model = handoff_model(&cpus, delay, |p| floor_step_us(times, *frames, p));
        let run_model = handoff_model(&cpus, delay, |p| last[i].1.iter().find(|t| t.name == p).map_or(0.0, |t| t.step_us_per_frame));
        let (mut with_floor, mut with_run) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            with_floor.push(floor_model.run(model_frames).expect("hand-off model"));
            with_run.push(run_model.run(model_frames).expect("hand-off model"));
        }
        let fps = |v: &[handoff::Measured]| v.iter().map(handoff::Measured::frames_per_s).collect::<Vec<_>>();
        let polls = |v: &[handoff::Measured]| v.iter().map(|m| m.empty_polls_per_frame).collect::<Vec<_>>();
        let (floor_fps, run_fps) = (fps(&with_floor), fps(&with_run));
        let (floor_polls, run_polls) = (polls(&with_floor), polls(&with_run));
        let (mf, mm) = (median(&floor_fps), median(&run_fps));
        println!(
            "  the OS's floor for the main job's graph (rivals_benches::handoff: the six processes on launch/sim.toml's CPUs, each spinning the last round's step times and handing on by yield-polling a counter in shared memory; no bus, no samples, no node code; {model_frames} frames, {rounds} alternating rounds after the runs):"
        );
        println!(
            "    with the floor's step times: {mf:.0} frames/s ({:.1} empty polls a frame), ratio {:.2} to the floor: what yield hand-offs alone cost on this machine",
            median(&floor_polls),
            mf / f
        );
        println!(
            "    with the run's step times:   {mm:.0} frames/s ({:.1} empty polls a frame), ratio {:.2}: the steps as the processes ran them, handed on with nothing else; the run reaches {:.2} of it",
            median(&run_polls),
            mm / f,
            m / mm
        );
    }
    println!("  where the time went in one process (last floor round; compute only):");
    for l in &last_floor {
        println!("    {l}");
    }
    for (layout, (sim_line, breakdown)) in layouts.iter().zip(&last) {
        println!("  [sim] ({layout}) {sim_line}");
        println!("  where the time went in {layout} (last round; wake-up: from the publish of the sample that made a process runnable to its step):");
        for l in breakdown {
            println!("    {}", l.line);
        }
    }
}

fn main() {
    let trials = env_or("PIPELINE_TRIALS", 1500) as u32;
    let realtime_frames = env_or("REALTIME_FRAMES", 10_000);
    let runs = std::env::temp_dir().join(format!("rivals-bench-pipeline-{}", std::process::id()));
    println!("pipeline: sim + render + perception + two learning agents (macro, 2 modules), seed 1, {trials} trials");
    let rounds = env_or("PIPELINE_ROUNDS", 3).max(1) as usize;
    let model_frames = env_or("PIPELINE_MODEL_FRAMES", 100_000);
    let layouts = env_list("PIPELINE_LAYOUTS", "sim.toml,lanes.toml");
    let layouts: Vec<&str> = layouts.iter().map(String::as_str).collect();
    let realtime_files = env_list("REALTIME_FILES", "record.toml,record-lanes.toml");
    for d in env_list("PIPELINE_COMMAND_DELAYS", "0,1,2") {
        let delay: u32 = d.parse().unwrap_or_else(|_| panic!("PIPELINE_COMMAND_DELAYS: {d:?} is not a number of frames"));
        lockstep(&runs, trials, rounds, model_frames, delay, &layouts);
    }
    if realtime_frames > 0 {
        println!(
            "realtime at 30 Hz with everything on: learning, the recorder of every service, `rivals hz` watching camera/passer/omni live; {realtime_frames} frames ({:.0} s) of each of {}",
            realtime_frames as f64 / 30.0,
            realtime_files.join(", ")
        );
        // The machine's floor: how late an idle core wakes at the same 30 Hz boundaries.
        let floor_ticks = env_or("REALTIME_FLOOR_TICKS", 300) as u32;
        for (cpu, p) in rivals_benches::idle_wakeup_floor(Duration::from_secs(1) / 30, floor_ticks) {
            println!("  floor: an idle CPU {cpu} woken at 30 Hz boundaries ({floor_ticks} ticks) is late by {}", p.us());
        }
        let frames_arg = format!("args.frames={realtime_frames}");
        let layouts_var = std::env::var("REALTIME_LAYOUTS").unwrap_or_default();
        let layouts: Vec<Vec<&str>> = layouts_var.split('|').map(|l| l.split(';').map(str::trim).filter(|s| !s.is_empty()).collect()).collect();
        let realtime_rounds = env_or("REALTIME_ROUNDS", 1).max(1);
        for round in 0..realtime_rounds {
            for (file, layout) in realtime_files.iter().flat_map(|f| layouts.iter().map(move |l| (f, l))) {
                println!("  round {}, {file}{}", round + 1, if layout.is_empty() { String::new() } else { format!(" with {}", layout.join(" ")) });
                let mut sets = vec!["run.mode=\"realtime\"", "run.rate_hz=30", "run.trials=100000", &frames_arg];
                sets.extend(layout.iter().copied());
                // The host's steal over the run: a vCPU the hypervisor holds back wakes late
                // whatever the run does, so the latency figures are read against it.
                let steal = Steal::start();
                let (line, _, breakdown) = launch_file(&runs, file, &sets, Some("camera/passer/omni"));
                println!("  [sim] {line} ({})", steal.label());
                for l in &breakdown {
                    println!("    {}", l.line);
                }
            }
        }
        println!("  goals: 0 deadline misses over 10,000 frames, frame-to-command p99 < 1 ms");
    }
    let _ = std::fs::remove_dir_all(&runs);
}
