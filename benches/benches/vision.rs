//! Cost per frame of rendering and of perception (segmentation + features + state indices),
//! for both cameras of one agent, at the default resolutions and at 640x480.
//!
//! `cargo bench -p rivals-benches --bench vision`

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rivals_benches::Percentiles;
use rivals_vision::{Cameras, Features, FrontCamera, OmniCamera, render_front, render_omni, scene, state_indices};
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

fn main() {
    let default = Cameras::default();
    measure(&format!("default: front {}x{}, omni {}x{} (one agent)", default.front.width, default.front.height, default.omni.size, default.omni.size), &default, 5000);
    let big = Cameras { front: FrontCamera { width: 640, height: 480, ..FrontCamera::default() }, omni: OmniCamera { size: 480, ..OmniCamera::default() } };
    measure("front 640x480, omni 480x480 (one agent)", &big, 300);
}
