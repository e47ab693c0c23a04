//! The robot's hardware paths:
//! * camera decode + resize per frame, 640x480 YUYV and MJPEG, into the default front image
//!   (64x48), full size, and the omni mirror unwarped into the 128x128 disc;
//! * motor command latency: a `command/passer` sample published over iceoryx2 to a real
//!   `rivals-motors` process until its bytes reach the emulated servo bus on a
//!   pseudo-terminal (the emulator's receive time of the goal velocity), p50 / p99.
//!
//! `cargo bench -p rivals-benches --bench hardware` (`HW_COMMANDS=2000` for more commands)

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rivals_benches::{Percentiles, env_or, helper};
use rivals_capture::convert::encode_yuyv;
use rivals_capture::{Converter, Geometry, OmniCalibration, PixelFormat, StreamFormat, mjpeg};
use rivals_contract::{Agent, Command as Cmd, topics};
use rivals_drive::dynamixel::to_units;
use rivals_drive::emulator::{EventKind, read_log};
use rivals_vision::{FrontCamera, OmniCamera};

/// A camera-like 640x480 RGB test image: coloured discs on a green field with some texture.
fn test_image(w: usize, h: usize) -> Vec<u8> {
    let mut rgb = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let p = &mut rgb[(y * w + x) * 3..][..3];
            p.copy_from_slice(&[40 + (x % 7) as u8, 140 + (y % 5) as u8, 50]);
            for (cx, cy, r, c) in [(200.0, 240.0, 30.0, [230u8, 120, 20]), (420.0, 200.0, 60.0, [30, 60, 220]), (320.0, 380.0, 45.0, [250, 240, 10])] {
                if ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt() < r {
                    p.copy_from_slice(&c);
                }
            }
        }
    }
    rgb
}

fn camera(label: &str, format: PixelFormat, raw: &[u8], geometry: Geometry, frames: usize) {
    let stream = StreamFormat { format, width: 640, height: 480, stride: 0, fps: 30.0 };
    let mut converter = Converter::new(geometry, stream).unwrap();
    let (w, h) = converter.out_size();
    let mut out = vec![0u8; w as usize * h as usize * 3];
    converter.convert(raw, 0, &mut out).unwrap();
    let mut times = Vec::with_capacity(frames);
    for i in 0..frames {
        let t = Instant::now();
        converter.convert(raw, i as u64, &mut out).unwrap();
        times.push(t.elapsed().as_nanos() as u64);
        std::hint::black_box(&out);
    }
    println!("  {label:<44} {}", Percentiles::of(&mut times).us());
}

fn cameras() {
    let rgb = test_image(640, 480);
    let yuyv = encode_yuyv(&rgb, 640, 480);
    let jpeg = mjpeg::encode(&rgb, 640, 480, 85).unwrap();
    let front = FrontCamera::default();
    let omni = OmniCamera::default();
    // The synthetic mirror calibration is for 320x240; scale it to 640x480.
    let mut calibration = OmniCalibration::synthetic();
    calibration.center = [calibration.center[0] * 2.0, calibration.center[1] * 2.0];
    calibration.inner_radius *= 2.0;
    calibration.outer_radius *= 2.0;
    calibration.radius_to_distance.iter_mut().for_each(|p| p[0] *= 2.0);
    println!("camera decode + resize per 640x480 frame, into the loaned image ({} kB YUYV, {} kB MJPEG)", yuyv.len() / 1000, jpeg.len() / 1000);
    for (name, format, raw) in [("YUYV", PixelFormat::Yuyv, &yuyv[..]), ("MJPEG", PixelFormat::Mjpeg, &jpeg[..])] {
        camera(&format!("{name} -> front {}x{}", front.width, front.height), format, raw, Geometry::Resize { width: front.width, height: front.height }, 300);
        camera(&format!("{name} -> 640x480 (no resize)"), format, raw, Geometry::Resize { width: 640, height: 480 }, 100);
        camera(&format!("{name} -> omni disc {}x{} (mirror unwarp)", omni.size, omni.size), format, raw, Geometry::Omni { camera: omni.clone(), calibration: calibration.clone() }, 300);
    }
}

fn motors(commands: usize) {
    let dir = std::env::temp_dir().join(format!("rivals-bench-hw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let drive = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/drives/turtlebot3.toml");
    let file = dir.join("motors.toml");
    std::fs::write(
        &file,
        format!(
            r#"[run]
mode = "realtime"
rate_hz = 100.0
external = ["command/passer", "robot/estop"]

[[process]]
name = "servos"
exe = "rivals-dynamixel-emulator"
args = ["--link", "${{run_dir}}/tty", "--ids", "1,2", "--log", "${{run_dir}}/servos.csv"]
publishes = []
subscribes = []
health_timeout_s = 0

[[process]]
name = "motors"
exe = "rivals-motors"
args = ["--agent", "passer", "--drive", "{drive}", "--port", "${{run_dir}}/tty"]
ends_run = true
"#
        ),
    )
    .unwrap();
    let id = rivals_bus::RunContext::unique("benchhw").run_id().to_string();
    let mut launcher =
        Command::new(helper("rivals")).args(["launch", file.to_str().unwrap(), "--quiet", "--run-id", &id, "--runs-dir"]).arg(&dir).stdout(Stdio::null()).spawn().expect("rivals launch");
    let ctx = rivals_bus::RunContext::new(&id).unwrap();
    let bus = rivals_bus::Bus::join(&ctx, "bench-commander").unwrap();
    let publisher = bus.publisher(&topics::COMMAND_PASSER).unwrap();
    let until = Instant::now() + Duration::from_secs(20);
    while publisher.subscriber_count() < 1 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(publisher.subscriber_count() >= 1, "the motor process did not subscribe");
    // Wait until the driver reports (it has opened and armed the servos).
    let reports = bus.subscriber(&topics::WHEELS_PASSER).unwrap();
    assert!(reports.wait_timeout(Duration::from_secs(20)).unwrap(), "no report from the motor driver");
    let mut sent = Vec::with_capacity(commands);
    for i in 0..commands {
        // Every command differs from the one before, so each one's goal velocity is a new value.
        let vx = 0.005 * (1 + i % 30) as f32;
        let header = publisher.send(i as u64, None, Cmd { agent: Agent::Passer.into(), vx, ..Cmd::default() }).unwrap();
        sent.push((header.publish_ns, vx));
        // 100 commands per second, paced by the clock (this is the commander's own rate).
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(publisher);
    // SAFETY: SIGINT to our own child, the launcher: it stops the run as Ctrl-C would.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let _ = launcher.wait();
    let log = read_log(&dir.join(&id).join("servos.csv")).expect("servo log");
    let config = rivals_drive::DriveConfig::load(Path::new(drive)).unwrap();
    let goals: Vec<(u64, i32)> = log.iter().filter(|e| e.id == 1).filter_map(|e| if let EventKind::GoalVelocity(v) = e.kind { Some((e.t_ns, v)) } else { None }).collect();
    let mut latencies = Vec::new();
    let mut next = 0;
    for (t, vx) in sent {
        let want = to_units(config.kinematics.inverse(vx as f64, 0.0, 0.0, config.max_wheel_speed).speeds[0]);
        if let Some(k) = goals[next..].iter().position(|(at, v)| *at >= t && *v == want) {
            latencies.push(goals[next + k].0 - t);
            next += k + 1;
        }
    }
    println!("motor command latency, command/passer -> bytes at the emulated servos ({} of {commands} commands matched)", latencies.len());
    println!("  {:<44} {}", "publish -> goal velocity received", Percentiles::of(&mut latencies).us());
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    cameras();
    motors(env_or("HW_COMMANDS", 1000) as usize);
}
