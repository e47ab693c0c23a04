//! Perception accuracy against ground truth.
//! `cargo run --release -p rivals-vision --example accuracy -- [SCENES] [SEED]`

fn main() {
    let mut args = std::env::args().skip(1);
    let scenes: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(1);
    let cams = rivals_vision::Cameras::default();
    let acc = rivals_vision::accuracy::evaluate(&cams, scenes, seed);
    let (p, pm, im) = acc.fractions();
    println!("perception vs ground truth, {scenes} random scenes (one frame per agent each), seed {seed}");
    println!("  front {}x{}, omni {}x{}", cams.front.width, cams.front.height, cams.omni.size, cams.omni.size);
    println!("  primitive state (61952) index equal:         {:6.2} %  (goal >= 97 %)", 100.0 * p);
    println!("  passer macro state (3773) index equal:       {:6.2} %  (goal >= 97 %)", 100.0 * pm);
    println!("  interceptor macro state (2695) index equal:  {:6.2} %  (goal >= 97 %)", 100.0 * im);
    println!("  omni bearing error: mean {:.3} deg, max {:.3} deg over {} bearings", acc.mean_angle_error_deg(), acc.angle_err_max.to_degrees(), acc.angle_count);
}
