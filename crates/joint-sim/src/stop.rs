//! Jerk-limited controlled stop from any state.
//!
//! The stop brings velocity and acceleration to zero with |jerk| ≤ J and
//! |acceleration| ≤ A, planned once in closed form when it begins (the
//! time-optimal profile of a jerk-driven double integrator): ramp the
//! acceleration at full jerk to a peak −a_p against the motion, hold it
//! (only if a_p reaches A), ramp it back to zero as the velocity reaches
//! zero. With σ = v₀ + a₀|a₀|/(2J) > 0 (mirrored otherwise),
//! a_p = √(J·v₀ + a₀²/2) if that is ≤ A, else a_p = A with a hold of
//! (v₀ + a₀²/(2J) − A²/J)/A. Each tick evaluates the piecewise-cubic plan
//! exactly, so position, velocity and acceleration are continuous: the stop
//! never jumps. A start acceleration beyond A (a trajectory braking harder
//! than the stop may) is first ramped back inside the limit; if that
//! overshoots zero velocity, the stop re-plans from where it is.

use mdlg_core::math::{abs, sqrt};
use mdlg_core::poly::State;

/// Limits of a stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopLimits {
    /// Maximum deceleration A [rad/s²], > 0.
    pub accel: f64,
    /// Maximum jerk J [rad/s³], > 0.
    pub jerk: f64,
}

/// Up to three phases of constant jerk: (jerk [rad/s³], duration \[s\]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Plan {
    from: State,
    phases: [(f64, f64); 3],
}

impl Plan {
    fn new(from: State, lim: StopLimits) -> Self {
        let (jm, am) = (lim.jerk, lim.accel);
        let (v0, a0) = (from.v, from.a);
        let sigma = v0 + a0 * abs(a0) / (2.0 * jm);
        // Mirror so that the motion to stop is positive (σ ≥ 0).
        let s = if sigma >= 0.0 { 1.0 } else { -1.0 };
        let (v, a) = (s * v0, s * a0);
        let mut ap = sqrt((jm * v + a * a / 2.0).max(0.0));
        let mut hold = 0.0;
        if ap > am {
            ap = am;
            hold = ((v + a * a / (2.0 * jm) - am * am / jm) / am).max(0.0);
        }
        // Phase 1: from a to −ap; phase 2: hold; phase 3: −ap to 0.
        let j1 = if a > -ap { -jm } else { jm };
        let t1 = abs(-ap - a) / jm;
        let t3 = ap / jm;
        Self {
            from,
            phases: [(s * j1, t1), (0.0, hold), (s * jm, t3)],
        }
    }

    fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.1).sum()
    }

    /// The state `t` \[s\] after the start (clamped to the plan's end).
    fn eval(&self, mut t: f64) -> State {
        let mut x = self.from;
        for &(j, d) in &self.phases {
            let h = t.min(d).max(0.0);
            x = State {
                p: x.p + x.v * h + 0.5 * x.a * h * h + j * h * h * h / 6.0,
                v: x.v + x.a * h + 0.5 * j * h * h,
                a: x.a + j * h,
            };
            t -= h;
            if t <= 0.0 {
                break;
            }
        }
        x
    }
}

/// A stop in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    plan: Plan,
    lim: StopLimits,
    elapsed: f64,
    state: State,
    done: bool,
}

impl Stop {
    /// A stop starting from `state`.
    pub fn new(state: State, lim: StopLimits) -> Self {
        let lim = StopLimits {
            accel: if lim.accel > 0.0 { lim.accel } else { 1.0 },
            jerk: if lim.jerk > 0.0 { lim.jerk } else { 1.0 },
        };
        Self {
            plan: Plan::new(state, lim),
            lim,
            elapsed: 0.0,
            state,
            done: false,
        }
    }

    /// Whether the joint is at rest.
    pub fn done(&self) -> bool {
        self.done
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The state `elapsed` \[s\] after the start of the first plan (no
    /// re-planning: exact when the start acceleration is within the limit).
    pub fn state_at(&self, elapsed: f64) -> State {
        self.plan.eval(elapsed)
    }

    /// The same profile started at `new_start` instead of `old_start`
    /// (both \[ns\]): the plan's start state is moved along the unbraked
    /// motion (rate 1) by the difference.
    pub fn retimed(&self, new_start: f64, old_start: f64) -> Self {
        let mut from = self.plan.from;
        from.p += (new_start - old_start) * 1e-9 * from.v;
        Stop::new(from, self.lim)
    }

    /// Duration of the first plan \[s\].
    pub fn duration(&self) -> f64 {
        self.plan.duration()
    }

    /// Time left in the current plan \[s\].
    pub fn remaining(&self) -> f64 {
        (self.plan.duration() - self.elapsed).max(0.0)
    }

    /// Advances by `dt` \[s\] and returns the new state.
    pub fn step(&mut self, dt: f64) -> State {
        if self.done || dt.is_nan() || dt <= 0.0 {
            return self.state;
        }
        self.elapsed += dt;
        let total = self.plan.duration();
        if self.elapsed < total {
            self.state = self.plan.eval(self.elapsed);
            return self.state;
        }
        let end = self.plan.eval(total);
        // Rounding leaves v, a at ~1e-16 of their scale: the plan ends at rest.
        let tiny_v = 1e-9 * (1.0 + abs(self.plan.from.v));
        if abs(end.v) <= tiny_v {
            self.state = State {
                p: end.p,
                v: 0.0,
                a: 0.0,
            };
            self.done = true;
        } else {
            // The start acceleration overshot zero velocity: plan again from
            // here, with the time left in this tick.
            let over = self.elapsed - total;
            self.plan = Plan::new(end, self.lim);
            self.elapsed = 0.0;
            self.state = end;
            if over > 0.0 {
                return self.step(over);
            }
        }
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stops_within_limits_without_jumps() {
        let lim = StopLimits {
            accel: 10.0,
            jerk: 200.0,
        };
        for (v0, a0) in [
            (1.0, 0.0),
            (-2.0, 5.0),
            (0.5, 9.0),
            (0.0, -3.0),
            (3.0, -10.0),
        ] {
            let mut s = Stop::new(
                State {
                    p: 0.3,
                    v: v0,
                    a: a0,
                },
                lim,
            );
            let dt = 1e-3;
            let mut prev = s.state();
            let mut n = 0;
            while !s.done() {
                let x = s.step(dt);
                assert!(abs(x.a) <= lim.accel + 1e-9, "{x:?}");
                assert!(abs(x.a - prev.a) <= lim.jerk * dt + 1e-9);
                assert!(abs(x.v - prev.v) <= (abs(prev.a) + lim.jerk * dt) * dt + 1e-9);
                prev = x;
                n += 1;
                assert!(n < 10_000, "stop from {v0} {a0} does not end");
            }
            // Time bound: |v|/A + 2A/J + the time to bring a0 to zero.
            let bound = abs(v0) / lim.accel + 2.0 * lim.accel / lim.jerk + abs(a0) / lim.jerk;
            assert!((n as f64) * dt <= bound + 0.01, "{n} ticks for {v0} {a0}");
        }
    }
}
