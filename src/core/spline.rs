//! Keyframe interpolation: per DOF, a C2 cubic spline through the keyframes,
//! clamped to zero velocity at both ends (docs/contract.md §3 step 1; paper
//! section 4.1, "a classical cubic spline scheme"). With two keyframes this
//! is the smoothstep `3s² − 2s³`, whose bell-shaped speed profile is the one
//! Abend et al. observed (paper section 2).

/// A clamped cubic spline over all DOFs of a pose vector.
#[derive(Debug, Clone)]
pub struct Spline {
    times: Vec<f64>,
    dofs: usize,
    /// Coefficients `[a, b, c, d]` of `a + b·u + c·u² + d·u³`, `u = t − tᵢ`,
    /// laid out `[segment][dof]`.
    coef: Vec<[f64; 4]>,
    /// The last keyframe, returned exactly at the last time.
    last: Vec<f64>,
}

impl Spline {
    /// Interpolates `values[k]` (a pose vector) at `times[k]`.
    ///
    /// Times must strictly increase and there must be at least two keyframes;
    /// the validated request guarantees both.
    pub fn interpolate(times: &[f64], values: &[&[f64]]) -> Self {
        assert!(times.len() >= 2 && times.len() == values.len());
        let n = times.len();
        let dofs = values[0].len();
        let segs = n - 1;
        let h: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let mut coef = vec![[0.0; 4]; segs * dofs];
        // Tridiagonal system for the knot slopes m (m₀ = mₙ₋₁ = 0):
        //   hᵢ mᵢ₋₁ + 2(hᵢ₋₁ + hᵢ) mᵢ + hᵢ₋₁ mᵢ₊₁ = 3(hᵢ δᵢ₋₁ + hᵢ₋₁ δᵢ),
        // the C2 condition at each interior knot, solved by the Thomas algorithm.
        let mut m = vec![0.0; n];
        let mut cp = vec![0.0; n];
        let mut dp = vec![0.0; n];
        for d in 0..dofs {
            let y = |k: usize| values[k][d];
            let delta = |k: usize| (y(k + 1) - y(k)) / h[k];
            m[0] = 0.0;
            m[n - 1] = 0.0;
            if n > 2 {
                for i in 1..n - 1 {
                    let a = h[i];
                    let b = 2.0 * (h[i - 1] + h[i]);
                    let c = h[i - 1];
                    let mut r = 3.0 * (h[i] * delta(i - 1) + h[i - 1] * delta(i));
                    let mut bb = b;
                    if i > 1 {
                        bb -= a * cp[i - 1];
                        r -= a * dp[i - 1];
                    }
                    cp[i] = c / bb;
                    dp[i] = r / bb;
                }
                m[n - 2] = dp[n - 2];
                for i in (1..n - 2).rev() {
                    m[i] = dp[i] - cp[i] * m[i + 1];
                }
            }
            for i in 0..segs {
                let dl = delta(i);
                coef[i * dofs + d] = [
                    y(i),
                    m[i],
                    (3.0 * dl - 2.0 * m[i] - m[i + 1]) / h[i],
                    (m[i] + m[i + 1] - 2.0 * dl) / (h[i] * h[i]),
                ];
            }
        }
        Self { times: times.to_vec(), dofs, coef, last: values[n - 1].to_vec() }
    }

    /// Knot times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// First and last time.
    pub fn span(&self) -> (f64, f64) {
        (self.times[0], self.times[self.times.len() - 1])
    }

    /// Number of segments (keyframes − 1).
    pub fn segments(&self) -> usize {
        self.times.len() - 1
    }

    /// The segment containing `t` (clamped to the span) and `u = t − tᵢ`.
    fn locate(&self, t: f64) -> (usize, f64) {
        let (t0, t1) = self.span();
        let t = t.clamp(t0, t1);
        let i = match self.times.binary_search_by(|x| x.total_cmp(&t)) {
            Ok(k) => k.min(self.segments() - 1),
            Err(k) => k - 1,
        };
        (i, t - self.times[i])
    }

    /// Pose at time `t` into `out`; exact at every knot.
    pub fn eval_into(&self, t: f64, out: &mut [f64]) {
        let (_, t1) = self.span();
        if t >= t1 {
            out.copy_from_slice(&self.last);
            return;
        }
        let (i, u) = self.locate(t);
        for (d, o) in out.iter_mut().enumerate() {
            let [a, b, c, e] = self.coef[i * self.dofs + d];
            *o = a + u * (b + u * (c + u * e));
        }
    }

    /// Pose at time `t`.
    pub fn eval(&self, t: f64) -> Vec<f64> {
        let mut v = vec![0.0; self.dofs];
        self.eval_into(t, &mut v);
        v
    }

    /// Velocity (degrees per second) at time `t` into `out`.
    pub fn velocity_into(&self, t: f64, out: &mut [f64]) {
        let (i, u) = self.locate(t);
        for (d, o) in out.iter_mut().enumerate() {
            let [_, b, c, e] = self.coef[i * self.dofs + d];
            *o = b + u * (2.0 * c + 3.0 * u * e);
        }
    }

    /// Acceleration (degrees per second²) of DOF `d` at time `t`.
    pub fn acceleration(&self, t: f64, d: usize) -> f64 {
        let (i, u) = self.locate(t);
        let [_, _, c, e] = self.coef[i * self.dofs + d];
        2.0 * c + 6.0 * u * e
    }

    /// Largest |velocity| of DOF `d` over segment `i`, degrees per second:
    /// the velocity is a quadratic, so its extremes lie at the ends or at
    /// its vertex.
    pub fn max_speed(&self, i: usize, d: usize) -> f64 {
        let h = self.times[i + 1] - self.times[i];
        self.max_speed_between(i, d, 0.0, h)
    }

    /// Largest |velocity| of DOF `d` over `[tᵢ + u0, tᵢ + u1]` within segment `i`.
    pub fn max_speed_between(&self, i: usize, d: usize, u0: f64, u1: f64) -> f64 {
        let [_, b, c, e] = self.coef[i * self.dofs + d];
        let v = |u: f64| b + u * (2.0 * c + 3.0 * u * e);
        let mut m = v(u0).abs().max(v(u1).abs());
        if e != 0.0 {
            let u = -c / (3.0 * e);
            if u > u0 && u < u1 {
                m = m.max(v(u).abs());
            }
        }
        m
    }

    /// The segment index containing `t`.
    pub fn segment_at(&self, t: f64) -> usize {
        self.locate(t).0
    }

    /// Interior extremes of DOF `d` over segment `i`: `(time, value)` at each
    /// zero of the velocity strictly inside the segment.
    pub fn interior_extremes(&self, i: usize, d: usize) -> Vec<(f64, f64)> {
        let [a, b, c, e] = self.coef[i * self.dofs + d];
        let h = self.times[i + 1] - self.times[i];
        let pos = |u: f64| a + u * (b + u * (c + u * e));
        // Roots of b + 2c u + 3e u² = 0.
        let mut roots = Vec::new();
        if e.abs() < 1e-300 {
            if c != 0.0 {
                roots.push(-b / (2.0 * c));
            }
        } else {
            let disc = 4.0 * c * c - 12.0 * e * b;
            if disc >= 0.0 {
                let s = disc.sqrt();
                roots.push((-2.0 * c - s) / (6.0 * e));
                roots.push((-2.0 * c + s) / (6.0 * e));
            }
        }
        roots.into_iter().filter(|&u| u > 0.0 && u < h).map(|u| (self.times[i] + u, pos(u))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spline(times: &[f64], ys: &[f64]) -> Spline {
        let vals: Vec<Vec<f64>> = ys.iter().map(|&y| vec![y, -2.0 * y]).collect();
        let refs: Vec<&[f64]> = vals.iter().map(|v| v.as_slice()).collect();
        Spline::interpolate(times, &refs)
    }

    #[test]
    fn passes_through_every_keyframe_exactly() {
        let t = [0.0, 0.3, 0.7, 1.6, 2.0];
        let y = [10.0, -5.0, 33.3, 2.5, 90.0];
        let s = spline(&t, &y);
        for (ti, yi) in t.iter().zip(y) {
            let v = s.eval(*ti);
            assert_eq!(v[0], yi);
            assert_eq!(v[1], -2.0 * yi);
        }
    }

    #[test]
    fn zero_velocity_at_both_ends() {
        let s = spline(&[0.0, 0.4, 1.0], &[0.0, 50.0, 20.0]);
        let mut v = [0.0; 2];
        s.velocity_into(0.0, &mut v);
        assert_eq!(v, [0.0, 0.0]);
        s.velocity_into(1.0, &mut v);
        assert!(v[0].abs() < 1e-9 && v[1].abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn c2_at_interior_knots() {
        let t = [0.0, 0.25, 0.5, 1.2, 1.5];
        let s = spline(&t, &[0.0, 40.0, -10.0, 60.0, 5.0]);
        let eps = 1e-7;
        for &k in &t[1..4] {
            let mut a = [0.0; 2];
            let mut b = [0.0; 2];
            s.velocity_into(k - eps, &mut a);
            s.velocity_into(k + eps, &mut b);
            assert!((a[0] - b[0]).abs() < 1e-3, "C1 at {k}: {a:?} {b:?}");
            let (al, ar) = (s.acceleration(k - eps, 0), s.acceleration(k + eps, 0));
            assert!((al - ar).abs() < 1e-3 * (1.0 + al.abs()), "C2 at {k}: {al} {ar}");
            // Position continuity from both sides.
            let (pl, pr) = (s.eval(k - 1e-12)[0], s.eval(k)[0]);
            assert!((pl - pr).abs() < 1e-9);
        }
    }

    #[test]
    fn two_keyframes_give_smoothstep_and_bell_speed() {
        let s = spline(&[0.0, 2.0], &[10.0, 30.0]);
        for k in 0..=20 {
            let t = k as f64 * 0.1;
            let x = t / 2.0;
            let expect = 10.0 + 20.0 * (3.0 * x * x - 2.0 * x * x * x);
            assert!((s.eval(t)[0] - expect).abs() < 1e-12);
        }
        // Peak speed at the middle: 1.5 · 20 / 2.
        assert!((s.max_speed(0, 0) - 15.0).abs() < 1e-12);
    }

    #[test]
    fn velocity_matches_finite_differences() {
        let s = spline(&[0.0, 0.3, 0.9, 1.0], &[5.0, -20.0, 45.0, 0.0]);
        let mut v = [0.0; 2];
        for k in 1..40 {
            let t = k as f64 * 0.025;
            s.velocity_into(t, &mut v);
            let fd = (s.eval(t + 1e-6)[0] - s.eval(t - 1e-6)[0]) / 2e-6;
            assert!((v[0] - fd).abs() < 1e-5 * (1.0 + fd.abs()), "t={t}: {} vs {fd}", v[0]);
        }
    }

    #[test]
    fn max_speed_bounds_sampled_speed() {
        let s = spline(&[0.0, 0.3, 0.9, 1.0], &[5.0, -20.0, 45.0, 0.0]);
        let mut v = [0.0; 2];
        for k in 0..=1000 {
            let t = k as f64 * 0.001;
            s.velocity_into(t, &mut v);
            let i = s.segment_at(t);
            assert!(v[0].abs() <= s.max_speed(i, 0) + 1e-9);
        }
    }

    #[test]
    fn sub_interval_speed_bounds_hold() {
        let s = spline(&[0.0, 0.3, 0.9, 1.0], &[5.0, -20.0, 45.0, 0.0]);
        let mut v = [0.0; 2];
        for k in 0..=600 {
            let t = 0.3 + k as f64 * 0.001;
            s.velocity_into(t, &mut v);
            let u = t - 0.3;
            let (lo, hi) = ((u / 0.1).floor() * 0.1, (u / 0.1).floor() * 0.1 + 0.1);
            assert!(v[0].abs() <= s.max_speed_between(1, 0, lo, hi.min(0.6)) + 1e-9, "t={t}");
        }
        assert!(s.max_speed_between(1, 0, 0.0, 0.1) < s.max_speed(1, 0));
    }

    #[test]
    fn interior_extremes_find_overshoot() {
        // Overshoot between a rise and a hold: the spline bulges above 45.
        let s = spline(&[0.0, 0.5, 1.0], &[0.0, 45.0, 45.0]);
        let ex: Vec<_> = (0..s.segments()).flat_map(|i| s.interior_extremes(i, 0)).collect();
        assert!(ex.iter().any(|&(_, y)| y > 45.0), "{ex:?}");
        for (t, y) in ex {
            assert!((s.eval(t)[0] - y).abs() < 1e-9);
        }
    }
}
