//! Perception agrees with ground truth (a smaller sample than the accuracy tool's 10,000).

#[test]
fn state_indices_match_ground_truth_on_random_scenes() {
    let acc = rivals_vision::accuracy::evaluate(&rivals_vision::Cameras::default(), 1500, 42);
    let (p, pm, im) = acc.fractions();
    assert!(p >= 0.96 && pm >= 0.96 && im >= 0.96, "primitive {p:.3}, passer macro {pm:.3}, interceptor macro {im:.3}");
    assert!(acc.mean_angle_error_deg() < 0.5, "mean bearing error {:.3} deg", acc.mean_angle_error_deg());
}
