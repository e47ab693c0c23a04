//! Cost per frame of rendering and of perception (segmentation + features + state indices),
//! for both cameras of one agent, at the default resolutions and at 640x480; and perception of
//! consecutive frames of trials (the robots driving), segmenting each whole image against
//! segmenting only where a frame states it changed (`Segmenter`), in alternating rounds.
//!
//! `cargo bench -p rivals-benches --bench vision`

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rivals_benches::{Percentiles, median};
use rivals_contract::PixelBox;
use rivals_vision::segment::{Segmenter, segment};
use rivals_vision::{Cameras, Drawn, Features, FrontCamera, OmniCamera, render_front, render_front_over, render_omni, render_omni_over, scene, state_indices};
use rivals_world::{Robot, World, WorldConfig};

fn measure(label: &str, cams: &Cameras, frames: usize) {
    let mut world = World::new(WorldConfig::default(), 3).unwrap();
    world.start_trial();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut front = vec![0u8; cams.front.width as usize * cams.front.height as usize * 3];
    let mut omni = vec![0u8; cams.omni.size as usize * cams.omni.size as usize * 3];
    let (mut render, mut perceive) = (Vec::new(), Vec::new());
    for _ in 0..frames {
        rivals_vision::accuracy::random_scene(&mut world, &mut rng);
        let t0 = Instant::now();
        let seen = scene(&world, Robot::Passer);
        render_front(&cams.front, &seen, &mut front);
        render_omni(&cams.omni, &seen, &mut omni);
        let t1 = Instant::now();
        let f = Features::from_images(Robot::Passer, cams, &front, &omni);
        std::hint::black_box(state_indices(Robot::Passer, &f));
        let t2 = Instant::now();
        render.push((t1 - t0).as_nanos() as u64);
        perceive.push((t2 - t1).as_nanos() as u64);
    }
    println!("{label}");
    println!("  render both cameras      {}", Percentiles::of(&mut render).us());
    println!("  perceive both cameras    {}", Percentiles::of(&mut perceive).us());
}

/// What the passer sees in consecutive frames of a few trials (the robots driving).
fn trial_scenes(frames: usize) -> Vec<Vec<rivals_vision::camera::Seen>> {
    let mut world = World::new(WorldConfig::default(), 5).unwrap();
    world.start_trial();
    (0..frames)
        .map(|i| {
            let t = i as f64 * 0.05;
            if world.step([0.6, 0.3 * t.sin(), 0.8 * t.cos()], [0.5, -0.4, 0.5 * (1.3 * t).sin()]).outcome.is_some() {
                world.start_trial();
            }
            scene(&world, Robot::Passer)
        })
        .collect()
}

/// Segmentation of consecutive frames as the pipeline meets them: each frame is drawn into one
/// of a few reused slots (as a publisher's are), over what that slot held, and stated against
/// the frame before (the boxes of both renders); then it is segmented whole, or only where it
/// changed. Only the segmentation is timed; the two alternate in rounds.
fn sequence(cams: &Cameras, frames: usize) {
    let scenes = trial_scenes(frames);
    let (fw, ow) = (cams.front.width as usize, cams.omni.size as usize);
    let run = |stated: bool| {
        // Per slot: the front image and what was drawn into it, the omni image and its.
        type Slot = (Vec<u8>, Option<Drawn>, Vec<u8>, Option<Drawn>);
        let mut slots: Vec<Slot> = (0..4).map(|_| (vec![0u8; fw * cams.front.height as usize * 3], None, vec![0u8; ow * ow * 3], None)).collect();
        let (mut sf, mut so) = (Segmenter::default(), Segmenter::default());
        let mut before: Option<(Drawn, Drawn)> = None;
        let mut spent = std::time::Duration::ZERO;
        for (i, seen) in scenes.iter().enumerate() {
            let slot = &mut slots[i % 4];
            let fd = render_front_over(&cams.front, seen, &mut slot.0, slot.1.as_ref());
            let od = render_omni_over(&cams.omni, seen, &mut slot.2, slot.3.as_ref());
            let capture = 1_000 + i as u64;
            let (fs, os): (Option<Vec<PixelBox>>, Option<Vec<PixelBox>>) = match &before {
                Some((bf, bo)) => (Some(fd.changed_since(bf)), Some(od.changed_since(bo))),
                None => (None, None),
            };
            let t = Instant::now();
            if stated {
                std::hint::black_box((sf.segment(&slot.0, fw, capture, fs.as_deref().map(|b| (capture - 1, b))), so.segment(&slot.2, ow, capture, os.as_deref().map(|b| (capture - 1, b)))));
            } else {
                std::hint::black_box((segment(&slot.0, fw), segment(&slot.2, ow)));
            }
            spent += t.elapsed();
            before = Some((fd.clone(), od.clone()));
            (slot.1, slot.3) = (Some(fd), Some(od));
        }
        if stated {
            assert_eq!((sf.counts().1, so.counts().1), (scenes.len() as u64 - 1, scenes.len() as u64 - 1), "every frame after the first from its statement");
        }
        spent.as_secs_f64() * 1e6 / scenes.len() as f64
    };
    let (mut whole, mut stated) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        whole.push(run(false));
        stated.push(run(true));
    }
    println!(
        "  segment {} consecutive frames of both cameras: whole images {:.2} us a frame (rounds {:.2?}), only where they changed {:.2} us (rounds {:.2?})",
        scenes.len(),
        median(&whole),
        whole,
        median(&stated),
        stated
    );
}

fn main() {
    let default = Cameras::default();
    measure(&format!("default: front {}x{}, omni {}x{} (one agent)", default.front.width, default.front.height, default.omni.size, default.omni.size), &default, 5000);
    sequence(&default, 3000);
    let big = Cameras { front: FrontCamera { width: 640, height: 480, ..FrontCamera::default() }, omni: OmniCamera { size: 480, ..OmniCamera::default() } };
    measure("front 640x480, omni 480x480 (one agent)", &big, 300);
}
