//! Synthetic raw frames (YUYV front, MJPEG omni through a mirror calibration) come back through
//! the file source and the converter as images perception reads like the simulator's own.

use std::collections::HashMap;
use std::time::Duration;

use rivals_capture::synth::{CALIBRATION_FILE, SynthOptions, camera_dir, synthesize_with};
use rivals_capture::{Converter, DirSource, FrameSource, Geometry, OmniCalibration, PixelFormat};
use rivals_contract::{Agent, CameraKind};
use rivals_vision::{Features, robot, to_percept};

fn converted(root: &std::path::Path, agent: Agent, camera: CameraKind, geometry: Geometry) -> Vec<Vec<u8>> {
    let mut source = DirSource::open(&camera_dir(root, agent, camera), false).unwrap();
    let mut converter = Converter::new(geometry, source.format()).unwrap();
    let (w, h) = converter.out_size();
    let mut images = Vec::new();
    loop {
        let mut image = vec![0u8; w as usize * h as usize * 3];
        let next = source.next_frame(Duration::ZERO, &mut |raw| converter.convert(raw.data, raw.index, &mut image)).unwrap();
        if next != rivals_capture::Next::Frame {
            return images;
        }
        images.push(image);
    }
}

#[test]
fn raw_frames_convert_back_to_what_the_simulator_renders() {
    let root = std::env::temp_dir().join(format!("rivals-roundtrip-{}", std::process::id()));
    let options = SynthOptions { frames: 20, front_format: PixelFormat::Yuyv, omni_format: PixelFormat::Mjpeg, ..SynthOptions::default() };
    let mut reference: HashMap<(u32, Agent, CameraKind), Vec<u8>> = HashMap::new();
    synthesize_with(&root, &options, |frame, agent, camera, rgb| {
        reference.insert((frame, agent, camera), rgb.to_vec());
    })
    .unwrap();
    let cams = &options.scene.cameras;
    let calibration = OmniCalibration::load(&root.join(CALIBRATION_FILE)).unwrap();
    let (mut same_state, mut total, mut ball_seen) = (0, 0, 0);
    for agent in Agent::ALL {
        let fronts = converted(&root, *agent, CameraKind::Front, Geometry::Resize { width: cams.front.width, height: cams.front.height });
        let omnis = converted(&root, *agent, CameraKind::Omni, Geometry::Omni { camera: cams.omni.clone(), calibration: calibration.clone() });
        assert_eq!((fronts.len(), omnis.len()), (20, 20));
        for frame in 0..20u32 {
            let f = &fronts[frame as usize];
            let sim_front = &reference[&(frame, *agent, CameraKind::Front)];
            // YUYV through an integer-scale resize: every pixel within the colour rounding.
            let worst = f.iter().zip(sim_front).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
            assert!(worst <= 8, "frame {frame} {agent:?} front: a pixel is off by {worst}");
            let sim_omni = &reference[&(frame, *agent, CameraKind::Omni)];
            let ours = to_percept(*agent, 1, frame, &Features::from_images(robot(*agent), cams, f, &omnis[frame as usize]));
            let sims = to_percept(*agent, 1, frame, &Features::from_images(robot(*agent), cams, sim_front, sim_omni));
            assert_eq!(ours.visible, sims.visible, "frame {frame} {agent:?}: visibility");
            total += 1;
            same_state += (ours.state_macro == sims.state_macro) as u32;
            let angle = (ours.features.ball_omni_angle - sims.features.ball_omni_angle).abs();
            if sims.visible & rivals_contract::VIS_BALL_OMNI != 0 {
                ball_seen += 1;
                assert!(!(0.15..=std::f32::consts::TAU - 0.15).contains(&angle), "frame {frame} {agent:?}: ball bearing {} vs {}", ours.features.ball_omni_angle, sims.features.ball_omni_angle);
            }
        }
    }
    assert!(ball_seen > 0, "the ball must be seen on the omni images for the bearing check to mean anything");
    // The mirror's resampling moves a blob's centroid by a pixel or so: a state at a bin edge may differ.
    assert!(same_state * 10 >= total * 9, "macro states agree in only {same_state} of {total} frames");
    std::fs::remove_dir_all(&root).unwrap();
}
