//! The live view: a realtime run of the main job with `rivals-view` in its graph, watched by a
//! Foxglove WebSocket client (the protocol the Foxglove app speaks): it subscribes, then receives
//! a camera image and a command, decoded.

use std::io::ErrorKind;
use std::net::TcpStream;
use std::process::Command;
use std::time::{Duration, Instant};

use base64::Engine as _;
use rivals_tests::{Scratch, assert_nothing_left, logged_pids, unique_run_id, wait_until};
use serde_json::{Value, json};
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

#[test]
fn a_foxglove_client_receives_camera_images_and_commands_of_a_live_run() {
    let s = Scratch::new("view");
    let id = unique_run_id("view");
    let main = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch/sim.toml")).unwrap();
    let file = s.write("view.toml", &format!("{main}\n[[process]]\nname = \"view\"\nexe = \"rivals-view\"\nargs = [\"--port\", \"0\"]\n"));
    let mut launcher = Command::new(rivals_tests::bin("rivals"))
        .args(["launch", file.to_str().unwrap(), "--quiet", "--run-id", &id, "--set", "run.mode=\"realtime\"", "--set", "run.trials=100000"])
        .current_dir(&s.path)
        .spawn()
        .unwrap();
    let dir = s.path.join("runs").join(&id);
    // The view says where it serves.
    let mut port = None;
    let up = wait_until(Duration::from_secs(60), || {
        let log = std::fs::read_to_string(dir.join("logs/view.log")).unwrap_or_default();
        port = log.lines().find_map(|l| l.split("ws://127.0.0.1:").nth(1)).and_then(|r| r.split_whitespace().next()).and_then(|p| p.parse::<u16>().ok());
        port.is_some()
    });
    assert!(up, "the view never said where it serves");
    let port = port.unwrap();

    let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let mut request = format!("ws://127.0.0.1:{port}/").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::client(request, stream).expect("WebSocket handshake");

    let mut channels: Vec<Value> = Vec::new();
    let mut subscribed = false;
    let (mut image, mut command) = (None, None);
    let end = Instant::now() + Duration::from_secs(60);
    while (image.is_none() || command.is_none()) && Instant::now() < end {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(e) => panic!("{e}"),
        };
        match msg {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "advertise" {
                    channels.extend(v["channels"].as_array().unwrap().iter().cloned());
                }
                let id_of = |topic: &str| channels.iter().find(|c| c["topic"] == topic).map(|c| c["id"].clone());
                if let (false, Some(cam), Some(cmd)) = (subscribed, id_of("camera/passer/front"), id_of("command/passer")) {
                    let sub = json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": cam}, {"id": 2, "channelId": cmd}]});
                    ws.send(Message::Text(sub.to_string().into())).unwrap();
                    subscribed = true;
                }
            }
            Message::Binary(b) if b.first() == Some(&1) => {
                // Message data: opcode, subscription id, log time, payload.
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let body: Value = serde_json::from_slice(&b[13..]).unwrap();
                let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
                assert!(log_time.abs_diff(now) < 3_600_000_000_000, "wall-clock log times: {log_time} vs {now}");
                match sub {
                    1 => image = Some(body),
                    2 => command = Some(body),
                    _ => {}
                }
            }
            _ => {}
        }
    }
    let image = image.expect("a camera image");
    let command = command.expect("a command");
    let cam = channels.iter().find(|c| c["topic"] == "camera/passer/front").unwrap();
    assert_eq!(cam["schemaName"], "foxglove.RawImage");
    let (w, h) = (image["width"].as_u64().unwrap(), image["height"].as_u64().unwrap());
    let pixels = base64::engine::general_purpose::STANDARD.decode(image["data"].as_str().unwrap()).unwrap();
    assert!(w > 0 && h > 0 && pixels.len() as u64 == w * h * 3 && image["encoding"] == "rgb8", "{w}x{h}, {} bytes", pixels.len());
    assert!(command["vx"].is_number() && command["reliability"].is_array() && command["agent"] == 0, "{command}");
    let _ = ws.close(None);

    // SAFETY: kill(2): Ctrl-C to our launcher.
    unsafe { libc::kill(launcher.id() as libc::pid_t, libc::SIGINT) };
    launcher.wait().unwrap();
    assert_nothing_left(&id, &logged_pids(&dir));
}
