//! Tests of the path check's closed forms (see the parent module).

use super::*;

#[test]
fn overshoot_is_the_cubic_s_interior_extreme_past_the_limit() {
    // Keyframes 0, 90, 80 at t = 0, 1, 2, zero end velocities: the C2
    // spline's velocity at t = 1 is 3(80 − 0)/4 = 60°/s, so the second
    // piece is the Hermite cubic from 90 (slope 60) to 80 (slope 0), whose
    // velocity 240u² − 300u + 60 vanishes at u = 1/4, where it reaches
    // 0.84375·90 + 0.140625·60 + 0.15625·80 = 96.875°.
    let values: [&[f64]; 3] = [&[0.0], &[90.0], &[80.0]];
    let spline = Spline::interpolate(&[0.0, 1.0, 2.0], &values);
    let (over, between) = overshoot(&spline, 0, -10.0, 90.0);
    assert!((over - 6.875).abs() < 1e-9, "{over}");
    assert_eq!(between, [1.0, 2.0]);
    // Within limits it is 0.
    assert_eq!(overshoot(&spline, 0, -10.0, 100.0).0, 0.0);
    // Below the lower limit alike (the mirrored motion).
    let values: [&[f64]; 3] = [&[0.0], &[-90.0], &[-80.0]];
    let spline = Spline::interpolate(&[0.0, 1.0, 2.0], &values);
    assert!((overshoot(&spline, 0, -90.0, 10.0).0 - 6.875).abs() < 1e-9);
}
