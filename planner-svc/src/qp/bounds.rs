//! Per-direction acceleration bounds.
//!
//! Every inequality of the planner's QP is a bound on the acceleration along one direction:
//! the torso's forward direction, its height, its yaw, or an arm joint. Joint-position limits
//! (eq. 11), braking-distance (viability) bounds, velocity limits, acceleration limits and the
//! balance-continuity bound (13) are each an interval on that acceleration. They are intersected
//! here, before the solve, in priority order, so that the QP never receives a contradictory pair:
//! when an interval would empty the intersection, the intersection collapses onto its point
//! closest to that interval and the conflict is reported (limits and braking win over ε).

/// A closed interval of accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    /// The interval `[lo, hi]`.
    pub fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }

    /// `[-m, m]`.
    pub fn symmetric(m: f64) -> Self {
        Self { lo: -m, hi: m }
    }

    /// Whether `a` lies inside, with an absolute tolerance.
    pub fn contains(&self, a: f64, tol: f64) -> bool {
        a >= self.lo - tol && a <= self.hi + tol
    }

    /// `a` clamped into the interval.
    pub fn clamp(&self, a: f64) -> f64 {
        a.clamp(self.lo, self.hi)
    }

    /// The part of `self` inside `other`, or, when they miss each other, the width-`MIN_WIDTH`
    /// end of `self` nearest to `other`: `other` is a wish that never overrules `self`.
    pub fn nearest_part(&self, other: &Interval) -> Interval {
        let (lo, hi) = (self.lo.max(other.lo), self.hi.min(other.hi));
        if lo <= hi {
            Interval::new(lo, hi)
        } else if other.hi < self.lo {
            Interval::new(self.lo, (self.lo + MIN_WIDTH).min(self.hi))
        } else {
            Interval::new((self.hi - MIN_WIDTH).max(self.lo), self.hi)
        }
    }
}

/// Smallest width an intersection is given, so that the QP keeps a strict interior; far below
/// any tolerance that matters (1e-9 m/s² over 1 ms moves a joint by 1e-15 m).
const MIN_WIDTH: f64 = 1e-9;

/// Gap below which two intervals count as touching rather than contradicting (m/s² or rad/s²;
/// the bisection and closed forms below round at about 1e-10).
const TOUCH_TOL: f64 = 1e-8;

/// Intersects `intervals` in the given priority order (highest first). Returns the intersection
/// and whether any interval had to be overruled.
pub fn intersect_by_priority(intervals: &[Interval]) -> (Interval, bool) {
    let mut cur = Interval::new(f64::NEG_INFINITY, f64::INFINITY);
    let mut conflict = false;
    for next in intervals {
        let lo = cur.lo.max(next.lo);
        let hi = cur.hi.min(next.hi);
        if lo <= hi {
            cur = Interval::new(lo, hi);
        } else {
            // Intervals that miss each other by a rounding error merely touch.
            conflict |= lo - hi > TOUCH_TOL;
            let point = if next.hi < cur.lo { cur.lo } else { cur.hi };
            cur = Interval::new(point, point);
        }
    }
    if cur.hi - cur.lo < MIN_WIDTH {
        let mid = 0.5 * (cur.lo + cur.hi);
        cur = Interval::new(mid - 0.5 * MIN_WIDTH, mid + 0.5 * MIN_WIDTH);
    }
    (cur, conflict)
}

/// Eq. (11) on the predicted position of eq. (7): q⁺ = q + (q̇ + a Δt) Δt ∈ [lo, hi].
pub fn position_bound(q: f64, qd: f64, lo: f64, hi: f64, dt_s: f64) -> Interval {
    let dt2 = dt_s * dt_s;
    Interval::new((lo - q - qd * dt_s) / dt2, (hi - q - qd * dt_s) / dt2)
}

/// Approach bound: the predicted velocity toward a limit at most the predicted distance to it
/// over `tau_s`, `q̇⁺ ≤ (hi − q⁺)/τ` (and its mirror), so that a coordinate pushed against its
/// limit slows down exponentially over τ instead of braking at the last moment.
///
/// Beyond the paper. Without it, a torso that the EE task and the arm's posture push up against
/// its height limit (a high reach) rides the jerk-limited braking bound: it accelerates toward
/// the limit until that bound brakes it at full deceleration, about every 0.1 s, and the base
/// feels each such pulse (torso speed jolts of ±0.03 m/s on the reach to (1, 0, 1.2)).
pub fn approach_bound(q: f64, qd: f64, lo: f64, hi: f64, tau_s: f64, dt_s: f64) -> Interval {
    let k = tau_s + dt_s;
    Interval::new((-(q - lo) / k - qd) / dt_s, ((hi - q) / k - qd) / dt_s)
}

/// Velocity limit on the predicted velocity: |q̇ + a Δt| ≤ v_max.
pub fn velocity_bound(qd: f64, v_max: f64, dt_s: f64) -> Interval {
    Interval::new((-v_max - qd) / dt_s, (v_max - qd) / dt_s)
}

/// Balance continuity, eq. (13): |a − a_pre| ≤ ε.
pub fn continuity_bound(a_pre: f64, epsilon: f64) -> Interval {
    Interval::new(a_pre - epsilon, a_pre + epsilon)
}

/// Braking-distance (viability) bound.
///
/// A one-step look-ahead (eq. 11) cannot stop a fast joint in time. After this step the joint
/// must still be able to stop before its limit with deceleration `brake` (m/s² or rad/s²),
/// reached only after `ramp_s` (the time the ε bound needs to swing the acceleration round; zero
/// for the arm): with q⁺ = q + v⁺ Δt, the stopping distance v⁺ ramp + v⁺²/(2 brake) must fit in
/// the remaining gap. Solving the quadratic for v⁺ gives the largest admissible velocity and
/// from it the bound on a = (v⁺ − q̇)/Δt.
pub fn braking_bound(
    q: f64,
    qd: f64,
    lo: f64,
    hi: f64,
    brake: f64,
    ramp_s: f64,
    dt_s: f64,
) -> Interval {
    let horizon = ramp_s + dt_s;
    let v_admissible = |gap: f64| {
        if gap <= 0.0 {
            0.0
        } else {
            let bt = brake * horizon;
            -bt + (bt * bt + 2.0 * brake * gap).sqrt()
        }
    };
    let v_up = v_admissible(hi - q);
    let v_down = v_admissible(q - lo);
    Interval::new((-v_down - qd) / dt_s, (v_up - qd) / dt_s)
}

/// Distance the discrete jerk-limited stop covers toward a limit (positive = toward).
///
/// The plan, from velocity `v0` after this cycle and this cycle's acceleration `a0`: every
/// following cycle i lowers the acceleration by `eps` (a_i = a0 − i·eps) until it reaches
/// `−brake` (or stays at a0 if that is already lower), and holds it until the velocity is no
/// longer positive; the update is eq. (7)'s semi-implicit Euler, v_i = v_{i−1} + a_i Δt,
/// x_i = x_{i−1} + v_i Δt. Returns the largest x_i, computed in closed form. Because the plan is
/// exactly what the next cycles may do under eq. (13), a state from which it stops in time
/// stays such a state when the plan's first step is taken.
fn discrete_stop_distance(v0: f64, a0: f64, brake: f64, eps: f64, dt: f64) -> f64 {
    let floor = a0.min(-brake);
    // Phase 1: cycles 1..=n1 with a_i = a0 − i eps > floor.
    let n1 = (((a0 - floor) / eps).ceil() - 1.0).max(0.0);
    // v(i) = v0 + Δt (a0 i − eps i (i + 1) / 2) for i in 0..=n1.
    let v_at = |i: f64| v0 + dt * (a0 * i - eps * i * (i + 1.0) / 2.0);
    // x(i) = Δt Σ_{m=1..i} v(m).
    let x_at = |i: f64| {
        dt * (i * v0 + dt * (a0 * i * (i + 1.0) / 2.0 - eps * i * (i + 1.0) * (i + 2.0) / 6.0))
    };
    // Larger root of v(i) = 0: −(eps/2) i² + (a0 − eps/2) i + v0/Δt = 0.
    let (qa, qb, qc) = (-0.5 * eps, a0 - 0.5 * eps, v0 / dt);
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        // The velocity never becomes positive during the swing, and after it the acceleration
        // is at `floor` < 0: the coordinate only moves away.
        return 0.0;
    }
    let root = (-qb - disc.sqrt()) / (2.0 * qa);
    if root < n1 {
        // Stops during the swing: the last positive velocity is at ceil(root) − 1.
        let last = (root.ceil() - 1.0).max(0.0);
        return x_at(last).max(0.0);
    }
    // Phase 2: constant `floor` from cycle n1 + 1 on.
    let v1 = v_at(n1);
    let x1 = x_at(n1);
    if v1 <= 0.0 {
        return x1.max(0.0);
    }
    let step = -floor * dt;
    let m = ((v1 / step).ceil() - 1.0).max(0.0);
    (x1 + dt * (m * v1 - step * m * (m + 1.0) / 2.0)).max(0.0)
}

/// Braking-distance bound for a coordinate whose acceleration may change only by `jerk · Δt`
/// per cycle (the torso under eq. 13).
///
/// The closed-form [`braking_bound`] is not enough there: its boundary asks for a jump of the
/// acceleration when it is reached, which eq. (13) forbids. This bound keeps the state inside the
/// set from which the discrete jerk-limited stop of [`discrete_stop_distance`] still ends before
/// the limit, so the next cycle can always continue with a − ε and the continuity bound never
/// has to be overruled. The largest admissible acceleration is found by bisection (the stopping
/// distance grows with it).
#[allow(clippy::too_many_arguments)]
pub fn jerk_limited_braking_bound(
    q: f64,
    qd: f64,
    lo: f64,
    hi: f64,
    brake: f64,
    eps: f64,
    a_max: f64,
    dt_s: f64,
) -> Interval {
    // Largest a in [−a_max, a_max] keeping a stop before `gap` for motion toward +.
    let upper = |v: f64, gap: f64| {
        let excess = |a: f64| {
            let v_next = v + a * dt_s;
            discrete_stop_distance(v_next, a, brake, eps, dt_s) + v_next * dt_s - gap
        };
        if excess(a_max) <= 0.0 {
            return a_max;
        }
        if excess(-a_max) > 0.0 {
            return -a_max;
        }
        let (mut ok, mut bad) = (-a_max, a_max);
        for _ in 0..60 {
            let mid = 0.5 * (ok + bad);
            if excess(mid) <= 0.0 {
                ok = mid;
            } else {
                bad = mid;
            }
        }
        ok
    };
    Interval::new(-upper(-qd, q - lo), upper(qd, hi - q))
}

/// Velocity limit for a coordinate under a jerk limit: after this cycle the acceleration must
/// still be able to swing to zero at `jerk` before the speed passes `v_max`,
/// v + aΔt + a²/(2 jerk) ≤ v_max (and its mirror). Riding this boundary and lowering the
/// acceleration by jerk·Δt per cycle stays inside it, so eq. (13) never has to give way.
pub fn jerk_limited_velocity_bound(qd: f64, v_max: f64, jerk: f64, dt_s: f64) -> Interval {
    // Largest a ≥ 0 with a²/(2 jerk) + a Δt + (v − v_max) ≤ 0; below zero, the plain bound.
    let upper = |v: f64| {
        let disc = dt_s * dt_s + 2.0 * (v_max - v) / jerk;
        if v <= v_max && disc >= 0.0 {
            jerk * (-dt_s + disc.sqrt())
        } else {
            (v_max - v) / dt_s
        }
    };
    Interval::new(-upper(-qd), upper(qd))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pushed toward a limit 10 mm away at up to 1 m/s², from 0.04 m/s (inside the bound's
    /// set: at most 10 mm / τ), the coordinate slows down at no more than (10 mm / τ) / τ and
    /// creeps onto the limit without reaching it.
    #[test]
    fn the_approach_bound_slows_a_coordinate_down_before_its_limit() {
        let (dt, tau, hi) = (1e-3, 0.2, 0.01);
        let (mut q, mut v) = (0.0, 0.04);
        for _ in 0..3000 {
            let iv = approach_bound(q, v, -1.0, hi, tau, dt);
            let a = iv.hi.min(1.0);
            v += a * dt;
            q += v * dt;
            assert!(q < hi, "reached the limit: {q}");
            assert!(a >= -(hi / tau) / tau - 1e-9, "decelerates gently: {a}");
        }
        assert!(hi - q < 1e-4, "converges onto the limit: {q}");
        let far = approach_bound(0.0, 0.0, -1.0, 1.0, tau, dt);
        assert!(
            far.lo < -100.0 && far.hi > 100.0,
            "far from the limits it is idle: {far:?}"
        );
        // A wish never overrules: disjoint, the nearest end of the interval stays.
        let iv = Interval::new(-1.0, 1.0);
        assert_eq!(
            iv.nearest_part(&Interval::new(-0.5, 0.5)),
            Interval::new(-0.5, 0.5)
        );
        let above = iv.nearest_part(&Interval::new(2.0, 3.0));
        assert!(above.hi == 1.0 && above.lo < 1.0 && above.lo > 0.99);
        let below = iv.nearest_part(&Interval::new(-3.0, -2.0));
        assert!(below.lo == -1.0 && below.hi > -1.0 && below.hi < -0.99);
    }

    #[test]
    fn priority_intersection_keeps_higher_priority() {
        let (i, c) = intersect_by_priority(&[Interval::new(-1.0, 1.0), Interval::new(0.5, 2.0)]);
        assert!(!c && i == Interval::new(0.5, 1.0));
        // A lower-priority interval entirely above collapses onto the upper end.
        let (i, c) = intersect_by_priority(&[Interval::new(-1.0, 1.0), Interval::new(3.0, 4.0)]);
        assert!(c && (i.lo - 1.0).abs() < 1e-9 && (i.hi - 1.0).abs() < 1e-9);
        let (i, c) = intersect_by_priority(&[Interval::new(-1.0, 1.0), Interval::new(-5.0, -4.0)]);
        assert!(c && (i.lo + 1.0).abs() < 1e-9);
        assert!(i.lo <= i.hi);
    }

    /// Drives a joint greedily toward its limit, as fast as the bounds allow, with the
    /// acceleration's rate of change limited to brake/ramp (as ε limits the torso) unless the
    /// braking bound overrules it (its priority in the planner). The joint must stop before
    /// its limit, and with a ramp the jerk limit should rarely need overruling.
    #[test]
    fn braking_bound_stops_before_the_limit() {
        let dt = 1e-3;
        for &(brake, ramp, a_max) in &[(5.0, 0.0, 10.0), (1.0, 0.15, 2.0), (0.5, 0.3, 1.0)] {
            let (lo, hi) = (-1.0, 0.3);
            let (mut q, mut v, mut a) = (0.0f64, 0.0f64, 0.0f64);
            let mut max_q = f64::MIN;
            let mut overruled = 0;
            for _ in 0..20_000 {
                let jerk_step = if ramp > 0.0 {
                    brake / ramp * dt
                } else {
                    f64::INFINITY
                };
                let (iv, conflict) = intersect_by_priority(&[
                    Interval::symmetric(a_max),
                    position_bound(q, v, lo, hi, dt),
                    braking_bound(q, v, lo, hi, brake, ramp, dt),
                    continuity_bound(a, jerk_step),
                ]);
                overruled += conflict as u32;
                a = iv.hi;
                v += a * dt;
                q += v * dt;
                max_q = max_q.max(q);
            }
            assert!(
                max_q <= hi + 1e-9,
                "brake {brake} ramp {ramp}: reached {max_q}"
            );
            assert!(
                hi - q < 1e-3,
                "brake {brake}: settles at the limit, q = {q}"
            );
            assert!(
                overruled <= 50,
                "brake {brake} ramp {ramp}: {overruled} overrules"
            );
        }
    }

    #[test]
    fn position_and_velocity_bounds_are_exact_one_step() {
        let dt = 1e-3;
        let b = position_bound(0.2, 1.0, -1.0, 0.2015, dt);
        // At the upper bound the predicted position lands exactly on the limit.
        let q_next = 0.2 + (1.0 + b.hi * dt) * dt;
        assert!((q_next - 0.2015).abs() < 1e-12);
        let v = velocity_bound(2.9, 3.0, dt);
        assert!((2.9 + v.hi * dt - 3.0).abs() < 1e-12 && (2.9 + v.lo * dt + 3.0).abs() < 1e-12);
    }

    /// Riding the jerk-limited bounds as greedily as they allow never needs ε overruled and
    /// never crosses the limit.
    #[test]
    fn jerk_limited_bounds_are_consistent_with_continuity() {
        let dt = 1e-3;
        let (eps, brake, a_max, v_max) = (0.02, 1.0, 2.0, 0.3);
        let jerk = eps / dt;
        let (lo, hi) = (0.25, 0.45);
        for &start_v in &[0.0, 0.2, -0.25] {
            let (mut q, mut v, mut a) = (0.30f64, start_v, 0.0f64);
            let mut max_q = f64::MIN;
            let mut overruled = 0;
            for _ in 0..8_000 {
                let (iv, conflict) = intersect_by_priority(&[
                    Interval::symmetric(a_max),
                    position_bound(q, v, lo, hi, dt),
                    jerk_limited_braking_bound(q, v, lo, hi, brake, eps, a_max, dt),
                    jerk_limited_velocity_bound(v, v_max, jerk, dt),
                    continuity_bound(a, eps),
                ]);
                overruled += conflict as u32;
                a = iv.hi;
                v += a * dt;
                q += v * dt;
                max_q = max_q.max(q);
                assert!(v <= v_max + 1e-9, "speed {v}");
            }
            assert_eq!(overruled, 0, "start speed {start_v}: q {q} v {v} a {a}");
            assert!(max_q <= hi + 1e-9, "reached {max_q}");
            assert!(hi - q < 2e-3, "settles near the limit: {q}");
        }
    }

    /// The closed form against stepping the plan.
    #[test]
    fn discrete_stop_distance_matches_stepping() {
        let dt = 1e-3;
        for &(v0, a0, brake, eps) in &[
            (0.5, 0.0, 1.0, 0.02),
            (0.5, 1.5, 1.0, 0.02),
            (0.01, 0.6, 1.0, 0.02),
            (-0.01, 0.6, 1.0, 0.02),
            (-0.3, 0.1, 1.0, 0.02),
            (0.2, -1.5, 1.0, 0.02),
            (1.0, 0.3, 2.0, 1.0),
        ] {
            let floor = f64::min(a0, -brake);
            let (mut v, mut x, mut a, mut best) = (v0, 0.0f64, a0, 0.0f64);
            for _ in 0..100_000 {
                a = (a - eps).max(floor);
                v += a * dt;
                if v <= 0.0 && a <= 0.0 && x >= best {
                    break;
                }
                x += v * dt;
                best = best.max(x);
            }
            let d = discrete_stop_distance(v0, a0, brake, eps, dt);
            assert!((d - best).abs() < 1e-9, "{v0} {a0}: {d} vs {best}");
        }
    }
}
