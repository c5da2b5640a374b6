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

#[test]
fn a_certificate_covers_an_interval_only_where_every_instant_in_it_was_checked() {
    let (a, b) = (Pair { limb: 7, other: Other::Obstacle(0) }, Pair { limb: 8, other: Other::Limb(0) });
    let c = Certificate {
        times: vec![0.0, 0.25, 0.5, 0.75, 1.0],
        pairs: vec![a, b],
        // b was not held to the clearance at 0.75 (it collided there before).
        checked: vec![vec![true, true], vec![true, true], vec![true, true], vec![true, false], vec![true, true]],
    };
    let samples = [0.0, 0.5, 1.0];
    assert_eq!(c.covers(a, &samples), [true, true]);
    assert_eq!(c.covers(b, &samples), [true, false], "an unchecked instant inside the second");
    assert_eq!(c.covers(b, &[0.0, 0.75, 1.0]), [false, false], "an unchecked end");
    assert_eq!(c.covers(a, &[0.1, 0.5, 1.0]), [false, true], "an end that is not a checked instant");
    assert_eq!(c.covers(a, &[0.0, 1.0]), [true]);
    assert_eq!(c.covers(Pair { limb: 9, other: Other::Obstacle(0) }, &samples), [false, false], "a pair not checked");
}
