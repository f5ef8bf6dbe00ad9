//! A servo axis at the torque level: cascaded position (P) and velocity
//! (PI) loops with velocity and torque feed-forward, a current loop modelled
//! as a first-order lag of its bandwidth, torque saturation, a gearbox with
//! ratio and efficiency, Coulomb and viscous friction, and a quantising
//! encoder on the motor shaft. Everything is referred to the joint side:
//! torques [N·m] and positions \[rad\] at the joint, with the rotor inertia
//! reflected through the ratio (`J_m·N²`).
//!
//! [`Axis`] is the drive (controller + actuator); [`RigidLoad`] is the
//! simplest plant (one inertia), used in tests; the arm model supplies the
//! real one.

use core::f64::consts::PI;
use mdlg_core::math::floor;
use mdlg_core::poly::State;

/// Drive parameters, referred to the joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    /// Gear ratio N (motor revolutions per joint revolution).
    pub gear_ratio: f64,
    /// Gearbox efficiency, 0 < η ≤ 1 (applied to motor torque).
    pub efficiency: f64,
    /// Motor rotor inertia [kg·m²] (motor side).
    pub rotor_inertia: f64,
    /// Peak torque at the joint [N·m].
    pub torque_limit: f64,
    /// Coulomb friction at the joint [N·m].
    pub coulomb: f64,
    /// Viscous friction at the joint [N·m·s/rad].
    pub viscous: f64,
    /// Current (torque) loop bandwidth \[Hz\].
    pub current_bandwidth_hz: f64,
    /// Encoder resolution [bits per motor revolution].
    pub encoder_bits: u32,
    /// Position loop gain [1/s].
    pub kp: f64,
    /// Velocity loop gain [N·m·s/rad].
    pub kv: f64,
    /// Velocity loop integral corner [rad/s] (PI zero: `kv·(1 + ki/s)`).
    pub ki: f64,
    /// Velocity filter bandwidth \[Hz\] (on the encoder difference).
    pub velocity_filter_hz: f64,
}

/// Load inertias seen by each IRB 4600 axis (estimates, [kg·m²]) for gain
/// design: arm stretched, no payload; see `docs/irb4600.md` for masses.
pub const IRB4600_LOAD_INERTIA: [f64; 6] = [300.0, 350.0, 90.0, 4.0, 3.0, 0.3];

impl DriveParams {
    /// Parameters for IRB 4600 axis `axis` (0 ..= 5) from the estimates in
    /// `docs/irb4600.md` (ratios 150/150/140/110/100/70, rotor inertias
    /// 2.5e-3/2.5e-3/2e-3/3e-4/3e-4/1.5e-4 kg·m², 1 kHz current loop,
    /// 20-bit encoders), with gains for a 40 Hz velocity loop and a 10 Hz
    /// position loop on `load_inertia` plus the reflected rotor. Peak joint
    /// torques 2500/4000/2000/600/600/300 N·m are estimates sized to hold the
    /// estimated arm (`assets/irb4600`, 2.1 kN·m of gravity on axis 2) with
    /// its 40 kg payload at full reach; the paper's V-REP limits (1000 N·m,
    /// 250 N·m) cannot hold those masses.
    pub fn irb4600(axis: usize, load_inertia: f64) -> Self {
        let a = axis.min(5);
        let ratio = [150.0, 150.0, 140.0, 110.0, 100.0, 70.0][a];
        let rotor = [2.5e-3, 2.5e-3, 2e-3, 3e-4, 3e-4, 1.5e-4][a];
        let limit = [2500.0, 4000.0, 2000.0, 600.0, 600.0, 300.0][a];
        let mut p = Self {
            gear_ratio: ratio,
            efficiency: 0.9,
            rotor_inertia: rotor,
            torque_limit: limit,
            coulomb: [25.0, 40.0, 20.0, 6.0, 6.0, 3.0][a],
            viscous: [10.0, 10.0, 10.0, 3.0, 3.0, 1.5][a],
            current_bandwidth_hz: 1000.0,
            encoder_bits: 20,
            kp: 0.0,
            kv: 0.0,
            ki: 0.0,
            velocity_filter_hz: 400.0,
        };
        p.tune(load_inertia, 40.0, 10.0);
        p
    }

    /// Inertia of the rotor seen at the joint [kg·m²].
    pub fn reflected_inertia(&self) -> f64 {
        self.rotor_inertia * self.gear_ratio * self.gear_ratio
    }

    /// Sets kv, ki, kp for a velocity loop of `vel_hz` and a position loop
    /// of `pos_hz` on `load_inertia` + the reflected rotor.
    pub fn tune(&mut self, load_inertia: f64, vel_hz: f64, pos_hz: f64) {
        let j = load_inertia + self.reflected_inertia();
        let wv = 2.0 * PI * vel_hz;
        self.kv = j * wv;
        self.ki = wv / 5.0;
        self.kp = 2.0 * PI * pos_hz;
    }
}

/// The drive of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Parameters.
    pub params: DriveParams,
    /// Estimated load inertia for torque feed-forward [kg·m²] (without the
    /// rotor, which is added).
    pub ff_inertia: f64,
    integ: f64,
    torque: f64,
    vel_est: f64,
    last_pos: Option<f64>,
}

/// What the drive measured and commanded in one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisOut {
    /// Encoder position at the joint \[rad\] (quantised).
    pub position: f64,
    /// Filtered velocity estimate [rad/s].
    pub velocity: f64,
    /// Torque command before the current loop [N·m].
    pub command: f64,
    /// Torque the motor applies through the gearbox [N·m] (after lag and
    /// saturation; friction is the plant's).
    pub torque: f64,
}

impl Axis {
    /// A drive at rest.
    pub fn new(params: DriveParams, ff_inertia: f64) -> Self {
        Self {
            params,
            ff_inertia,
            integ: 0.0,
            torque: 0.0,
            vel_est: 0.0,
            last_pos: None,
        }
    }

    /// Encoder reading of joint position `q` \[rad\].
    pub fn encoder(&self, q: f64) -> f64 {
        let counts = (1u64 << self.params.encoder_bits.min(40)) as f64 * self.params.gear_ratio;
        let step = 2.0 * PI / counts;
        floor(q / step + 0.5) * step
    }

    /// One control period `dt` \[s\]: reads the encoder at true joint
    /// position `q`, runs the loops against `reference` with extra
    /// feed-forward torque `ff_torque` [N·m] (gravity), and advances the
    /// current loop. Returns what the drive did; apply `torque` to the plant
    /// for `dt`.
    pub fn control(&mut self, reference: State, q: f64, ff_torque: f64, dt: f64) -> AxisOut {
        let p = self.params;
        let pos = self.encoder(q);
        let raw_v = match self.last_pos {
            Some(l) if dt > 0.0 => (pos - l) / dt,
            _ => 0.0,
        };
        self.last_pos = Some(pos);
        let alpha = if dt > 0.0 {
            let w = 2.0 * PI * p.velocity_filter_hz * dt;
            w / (1.0 + w)
        } else {
            0.0
        };
        self.vel_est += alpha * (raw_v - self.vel_est);
        // Position P → velocity command with feed-forward.
        let v_cmd = reference.v + p.kp * (reference.p - pos);
        let ev = v_cmd - self.vel_est;
        // Velocity PI → torque, plus inertia and external feed-forward.
        let j = self.ff_inertia + p.reflected_inertia();
        let unsat = p.kv * (ev + self.integ) + j * reference.a + ff_torque;
        // max/min, not clamp (see `Interpreter`): no float-formatting panic path.
        let cmd = unsat.max(-p.torque_limit).min(p.torque_limit);
        // Anti-windup: integrate only while not saturated in that direction.
        if cmd == unsat || (unsat > cmd) != (ev > 0.0) {
            self.integ += p.ki * ev * dt;
        }
        // Current loop: first-order lag, exact discretisation.
        let wc = 2.0 * PI * p.current_bandwidth_hz;
        let k = 1.0 - mdlg_core::math::powi(1.0 / (1.0 + wc * dt / 8.0), 8);
        self.torque += k * (cmd - self.torque);
        AxisOut {
            position: pos,
            velocity: self.vel_est,
            command: cmd,
            torque: self.torque * p.efficiency.clamp(0.01, 1.0),
        }
    }

    /// Friction torque at joint velocity `v` [N·m] (opposes motion; a
    /// smooth sign over ±1 mrad/s avoids chatter at rest).
    pub fn friction(&self, v: f64) -> f64 {
        let s = (v / 1e-3).clamp(-1.0, 1.0);
        -(self.params.coulomb * s + self.params.viscous * v)
    }
}

/// One rigid inertia driven by an axis (tests, and a joint without the arm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidLoad {
    /// Load inertia [kg·m²] (the rotor's reflected inertia is added).
    pub inertia: f64,
    /// Position \[rad\].
    pub q: f64,
    /// Velocity [rad/s].
    pub v: f64,
}

impl RigidLoad {
    /// Advances by `dt` \[s\] under drive torque `torque` and the axis's
    /// friction, in `substeps` semi-implicit Euler steps.
    pub fn step(&mut self, axis: &Axis, torque: f64, dt: f64, substeps: u32) {
        let n = substeps.max(1);
        let h = dt / f64::from(n);
        let j = self.inertia + axis.params.reflected_inertia();
        for _ in 0..n {
            let acc = (torque + axis.friction(self.v)) / j;
            self.v += acc * h;
            self.q += self.v * h;
        }
    }
}
