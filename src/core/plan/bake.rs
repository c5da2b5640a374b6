//! Baking the final motion into frames at an engine's rate, and checking
//! that playing them back keeps the clearance (docs/contract.md §7).

/// A grid time within this many frames of the last keyframe is the last
/// keyframe: a span that is a whole number of frames but for rounding
/// (0.99999999 s at 90 Hz) must not end with a frame a hair from another.
const GRID_SNAP_FRAMES: f64 = 1e-6;

/// The last whole frame of the grid `t0 + k/rate` within a span, and
/// whether it is (within [`GRID_SNAP_FRAMES`]) the end of the span.
fn grid_last(span: f64, rate: f64) -> (usize, bool) {
    let whole = span * rate;
    let last = (whole + GRID_SNAP_FRAMES).floor();
    (last as usize, (whole - last).abs() <= GRID_SNAP_FRAMES)
}

/// How many frames [`grid_times`] gives for an animation of `span`
/// seconds at `rate` frames per second (without materialising them).
pub fn grid_len(span: f64, rate: f64) -> usize {
    let (last, on_end) = grid_last(span, rate);
    last.saturating_add(if on_end { 1 } else { 2 })
}

/// Frame times at `rate` frames per second from `t0` to `t1`: `t0 + k/rate`
/// for every whole `k` up to the end, and `t1` itself, exactly, as the last.
pub fn grid_times(t0: f64, t1: f64, rate: f64) -> Vec<f64> {
    let (last, on_end) = grid_last(t1 - t0, rate);
    let mut times: Vec<f64> = (0..=last).map(|k| t0 + k as f64 / rate).collect();
    if on_end {
        if let Some(l) = times.last_mut() {
            *l = t1;
        }
    } else {
        times.push(t1);
    }
    times
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_the_rate_from_the_first_keyframe_and_ends_on_the_last() {
        let t = grid_times(0.0, 1.0, 90.0);
        assert_eq!(t.len(), 91);
        assert_eq!(grid_len(1.0, 90.0), 91);
        assert_eq!((t[0], t[90]), (0.0, 1.0));
        assert!((t[45] - 0.5).abs() < 1e-15);
        // 1.05 s at 30 Hz: 31 whole frames up to 1.0 s, then 1.05 itself.
        let t = grid_times(2.0, 3.05, 30.0);
        assert_eq!(t.len(), 33);
        assert_eq!(grid_len(1.05, 30.0), 33);
        assert!((t[31] - (2.0 + 31.0 / 30.0)).abs() < 1e-12 && t[32] == 3.05);
        // A whole number of frames but for rounding: no sliver at the end.
        let t = grid_times(0.0, 0.999_999_99, 90.0);
        assert_eq!(t.len(), 91);
        assert_eq!(*t.last().unwrap(), 0.999_999_99);
        // 30 s at 90 Hz, the case the old frame cap refused.
        assert_eq!(grid_len(30.0, 90.0), 2701);
    }
}
