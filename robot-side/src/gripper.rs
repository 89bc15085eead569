//! A gripper's stall as a robot side tells it from the gripper's feedback: the PiPER reports
//! its opening and effort (0x2A8), not whether its fingers stopped on something.
//!
//! Stalled: short of the target opening (by more than `tolerance_m`), the opening changing
//! slower than `speed_mps`, and the effort at 90 % of the commanded one or more, all for
//! `time_s`. A new target starts the watch afresh. Pure: samples and times in.

use shared_types::contract::GripperTarget;

/// Share of the commanded effort a stopped gripper must push with to count as stalled.
const EFFORT_SHARE: f64 = 0.9;

/// The watch's thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallRule {
    /// Slower than this counts as stopped, m/s.
    pub speed_mps: f64,
    /// Stopped and pushing this long: stalled, s.
    pub time_s: f64,
    /// Within this of the target the gripper has arrived, not stalled, m.
    pub tolerance_m: f64,
}

/// Watches one gripper's feedback for a stall.
#[derive(Debug, Clone, PartialEq)]
pub struct StallWatch {
    rule: StallRule,
    target: Option<GripperTarget>,
    /// The previous sample: its time, s, and opening, m.
    last: Option<(f64, f64)>,
    stopped_for_s: f64,
}

impl StallWatch {
    pub fn new(rule: StallRule) -> Self {
        Self {
            rule,
            target: None,
            last: None,
            stopped_for_s: 0.0,
        }
    }

    /// One feedback sample at `time_s`: the opening `width_m` and the effort `effort_nm` (its
    /// magnitude counts) while the gripper is driven to `target`. Returns whether it stalled.
    /// A sample no newer than the last (the same frame read twice) changes nothing.
    pub fn update(
        &mut self,
        time_s: f64,
        width_m: f64,
        effort_nm: f64,
        target: &GripperTarget,
    ) -> bool {
        if self.target.as_ref() != Some(target) {
            self.target = Some(*target);
            self.stopped_for_s = 0.0;
        }
        match self.last {
            Some((t, _)) if time_s <= t => {}
            Some((t, w)) => {
                let dt = time_s - t;
                let stopped = ((width_m - w) / dt).abs() < self.rule.speed_mps;
                let short = (width_m - target.width_m).abs() > self.rule.tolerance_m;
                let pushing =
                    target.effort_nm > 0.0 && effort_nm.abs() >= EFFORT_SHARE * target.effort_nm;
                if stopped && short && pushing {
                    self.stopped_for_s += dt;
                } else {
                    self.stopped_for_s = 0.0;
                }
                self.last = Some((time_s, width_m));
            }
            None => self.last = Some((time_s, width_m)),
        }
        self.stalled()
    }

    /// Whether the gripper has stalled on its current target.
    pub fn stalled(&self) -> bool {
        self.stopped_for_s >= self.rule.time_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULE: StallRule = StallRule {
        speed_mps: 0.002,
        time_s: 0.05,
        tolerance_m: 0.001,
    };

    #[test]
    fn stopped_short_while_pushing_is_a_stall_and_a_new_target_clears_it() {
        let close = GripperTarget {
            width_m: 0.0,
            effort_nm: 2.0,
        };
        let mut w = StallWatch::new(RULE);
        // Closing at 0.2 m/s: moving, not stalled.
        for k in 0..20 {
            let t = f64::from(k) * 0.005;
            assert!(!w.update(t, 0.05 - 0.2 * t, 0.5, &close));
        }
        // Stopped at 20 mm pushing at 1.9 N m: stalled 50 ms after the first sample that did
        // not move (the one at 0.1 s still arrived from 31 mm), feedback at 200 Hz.
        let mut stalled_at = None;
        for k in 20..60 {
            let t = f64::from(k) * 0.005;
            if w.update(t, 0.02, 1.9, &close) && stalled_at.is_none() {
                stalled_at = Some(t);
            }
        }
        let t = stalled_at.expect("stalls");
        assert!((t - 0.155).abs() < 1e-9, "{t}");
        // The same frame read twice changes nothing; a new target starts afresh.
        assert!(w.update(t, 0.02, 1.9, &close));
        let open = GripperTarget {
            width_m: 0.07,
            effort_nm: 2.0,
        };
        assert!(!w.update(0.301, 0.02, 1.9, &open));
        // Stopped at the target, or stopped without pushing: no stall.
        let mut w = StallWatch::new(RULE);
        for k in 0..40 {
            let t = f64::from(k) * 0.005;
            assert!(!w.update(t, 0.0005, 1.9, &close), "arrived");
        }
        let mut w = StallWatch::new(RULE);
        for k in 0..40 {
            let t = f64::from(k) * 0.005;
            assert!(!w.update(t, 0.02, 0.3, &close), "not pushing");
        }
    }
}
