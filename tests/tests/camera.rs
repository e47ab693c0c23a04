//! The camera process without a camera: raw frames recorded and played back through the
//! same decode path, and a missing camera failing clearly (so the restart policy applies).

use std::process::Command;

use rivals_tests::{Scratch, bin, rivals, unique_run_id};

#[test]
fn raw_frames_are_recorded_as_they_came() {
    let s = Scratch::new("rawrec");
    let synth = s.path.join("synth");
    let out = Command::new(bin("rivals-camera")).args(["--synthesize", synth.to_str().unwrap(), "--frames", "5"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recorded = s.path.join("recorded");
    for camera in ["passer-front", "passer-omni"] {
        let out = Command::new(bin("rivals-camera")).args(["--dir", synth.join(camera).to_str().unwrap(), "--record-raw", recorded.join(camera).to_str().unwrap(), "--frames", "5"]).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stdout).contains("recorded 5 raw frames"));
        let list = |d: &std::path::Path| {
            let mut v: Vec<(String, Vec<u8>)> =
                std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()).map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap())).collect();
            v.sort();
            v
        };
        assert_eq!(list(&recorded.join(camera)), list(&synth.join(camera)), "{camera}: the same files, byte for byte");
    }
}

#[test]
fn a_missing_camera_fails_its_process_and_names_the_device() {
    let s = Scratch::new("nocam");
    let out = Command::new(bin("rivals-camera")).args(["--device", "/dev/video-rivals-none", "--record-raw", s.path.join("x").to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/dev/video-rivals-none") && stderr.contains("plugged in"), "{stderr}");
    // In a run: the process exits non-zero with the reason, and the run says which process.
    let file = s.write(
        "cam.toml",
        "[run]\nmode = \"realtime\"\nexternal = [\"percept/passer\", \"world/trial_events\"]\n\n[[process]]\nname = \"camera\"\nexe = \"rivals-camera\"\nargs = [\"--device\", \"/dev/video-rivals-none\"]\nends_run = true\n",
    );
    let id = unique_run_id("nocam");
    let out = rivals(&s, &["launch", file.to_str().unwrap(), "--run-id", &id]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("process \"camera\" exited with code"), "{stderr}");
    let log = std::fs::read_to_string(s.path.join("runs").join(&id).join("logs/camera.log")).unwrap();
    assert!(log.contains("camera /dev/video-rivals-none: no such device (is the camera plugged in?)"), "{log}");
}

#[test]
fn raw_frames_recorded_into_an_mcap_play_back_through_the_same_path() {
    let s = Scratch::new("rawmcap");
    let synth = s.path.join("synth");
    let out = Command::new(bin("rivals-camera")).args(["--synthesize", synth.to_str().unwrap(), "--frames", "4"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let file = s.path.join("omni.mcap");
    let out = Command::new(bin("rivals-camera")).args(["--dir", synth.join("passer-omni").to_str().unwrap(), "--record-raw", file.to_str().unwrap(), "--frames", "4"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Played back from the MCAP and from the directory: the same raw frames.
    let mut from_mcap = rivals_capture::McapSource::open(&file, false).unwrap();
    let mut from_dir = rivals_capture::DirSource::open(&synth.join("passer-omni"), false).unwrap();
    use rivals_capture::FrameSource;
    assert_eq!(from_mcap.format(), from_dir.format());
    for _ in 0..4 {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        from_mcap
            .next_frame(std::time::Duration::ZERO, &mut |c| {
                a.extend_from_slice(c.data);
                Ok(())
            })
            .unwrap();
        from_dir
            .next_frame(std::time::Duration::ZERO, &mut |c| {
                b.extend_from_slice(c.data);
                Ok(())
            })
            .unwrap();
        assert!(!a.is_empty() && a == b);
    }
    assert_eq!(from_mcap.next_frame(std::time::Duration::ZERO, &mut |_| Ok(())).unwrap(), rivals_capture::Next::End);
    // And the process plays it (here: records it again, into a directory).
    let again = s.path.join("again");
    let out = Command::new(bin("rivals-camera")).args(["--mcap", file.to_str().unwrap(), "--camera", "omni", "--record-raw", again.to_str().unwrap(), "--frames", "4"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("recorded 4 raw frames of raw-frame recording"));
}
