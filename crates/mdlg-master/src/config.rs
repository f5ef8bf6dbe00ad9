//! Every protocol parameter of the master, named, with its default and the
//! reason for it. The defaults are the values the `circle` experiment and
//! the README's fault table were measured with.

use mdlg_core::math::sqrt;
use mdlg_wire::timing::Phy;

/// How fast stream time brakes in a path stop (a `Halt`): from rate 1 to 0
/// with bounded "acceleration" \[1/s\] and "jerk" \[1/s²\] of stream time.
///
/// It must equal the joints' own profile (`joint_sim::Config::path_stop`):
/// the joints brake by it, the master only predicts where on the path the
/// stop ends ([`crate::Event::StopCompleted`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathStop {
    /// Largest deceleration of stream time \[1/s\]. Default 5.
    pub accel: f64,
    /// Largest jerk of stream time \[1/s²\]. Default 100.
    pub jerk: f64,
}

impl Default for PathStop {
    fn default() -> Self {
        Self {
            accel: 5.0,
            jerk: 100.0,
        }
    }
}

impl PathStop {
    /// Duration of a stop from full rate \[s\]: a jerk phase of
    /// `accel / jerk`, a constant phase, a jerk phase (or two jerk phases of
    /// `√(1/jerk)` when `accel` is never reached). Default: 0.25 s.
    pub fn duration_s(&self) -> f64 {
        let tj = self.accel / self.jerk;
        if self.accel * tj >= 1.0 {
            2.0 * sqrt(1.0 / self.jerk)
        } else {
            tj + 1.0 / self.accel
        }
    }

    /// Stream time travelled during the stop \[s\]: the rate falls from 1
    /// to 0 along a profile symmetric about its midpoint, so half the
    /// duration. Default: 0.125 s.
    pub fn distance_s(&self) -> f64 {
        0.5 * self.duration_s()
    }
}

/// Where the master's frames go: the bus's bit rates and the controller's
/// own delays, used to stamp time syncs with their expected delivery instant
/// and to space segment frames by their time on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// Bit rates. Default CAN FD 1 / 5 Mbit/s.
    pub phy: Phy,
    /// Controller + transceiver delay from handing a frame over to the
    /// start of arbitration \[ns\]. Default 2 µs.
    pub tx_delay_ns: u64,
    /// The joints' receive processing delay from the end of a frame to its
    /// delivery \[ns\]. Default 5 µs.
    pub rx_delay_ns: u64,
}

impl Default for Link {
    fn default() -> Self {
        Self {
            phy: Phy::FD_1_5,
            tx_delay_ns: 2_000,
            rx_delay_ns: 5_000,
        }
    }
}

/// The master's protocol parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterConfig {
    /// The bus and the controller's delays.
    pub link: Link,
    /// Earliest a segment frame goes out before the instant its first row
    /// starts \[ns\]. Default 300 ms: more than the 20 ms acknowledgement
    /// timeout times the retries 10 % loss needs, and more than a path stop
    /// (0.25 s), so a joint that foresees an underrun still has the data
    /// to brake along; frames that fit go out before the start.
    pub lead_ns: u64,
    /// A segment frame not acknowledged by every joint this long after it
    /// last went out is sent again with the frames after it \[ns\].
    /// Default 20 ms: two status periods (10 ms), so a status frame that is
    /// late or lost once does not trigger a resend.
    pub ack_timeout_ns: u64,
    /// Frames resent from the lowest acknowledgement (go-back-N window).
    /// Default 4: a frame lost on one joint's receiver is usually alone,
    /// and the frames after it are usually held (the joint refuses them out
    /// of order), so four frames cover a burst without flooding the bus.
    pub window: u16,
    /// Time sync period while the joints' clocks settle \[ns\]: the first
    /// [`Self::sync_settle`] syncs after the master starts, and after each
    /// new stream, go out this often. Default 100 ms: a joint's clock
    /// drifts by ≤ 200 ppm, 20 µs per period, well inside a 1 ms servo tick,
    /// until its rate is fitted.
    pub sync_period_ns: u64,
    /// Syncs at [`Self::sync_period_ns`] before the period grows. Default
    /// 16: a joint's clock fits its rate to its last 16 syncs
    /// (`joint_sim::clock::WINDOW`), so by then every joint that heard them
    /// has a fitted rate.
    pub sync_settle: u8,
    /// Longest sync period once settled \[ns\]: after the settling syncs the
    /// period doubles at each sync up to this. Default 1 s: with the rate
    /// fitted the clocks keep within a few µs of the master between syncs
    /// (`circle --faults drift=200ppm`: README), and a sync costs about
    /// 130 bits, most of MDLg's overhead on a long move.
    pub sync_period_max_ns: u64,
    /// `Start` and `End` go out this many extra times after the first,
    /// [`Self::control_repeat_ns`] apart, against loss. Default 2.
    pub control_repeats: u8,
    /// Interval of those repetitions \[ns\]. Default 20 ms.
    pub control_repeat_ns: u64,
    /// While a stream is loaded, `Start` (and `End` once every segment frame
    /// has gone out) go out again every this many ns while a joint's status
    /// frames do not acknowledge them (their `started` / `ended` flags), so
    /// a joint that lost every copy learns them late rather than never;
    /// both are idempotent. Default 1 s.
    pub control_refresh_ns: u64,
    /// Offset of those refreshes from a time sync \[ns\]: a control frame
    /// queued at a sync instant would delay the sync and spoil its stamp.
    /// Default 0.5 ms.
    pub control_refresh_offset_ns: u64,
    /// Copies of a `Halt` (and of an emergency stop) \[frames\]. Default 3.
    pub halt_repeats: u8,
    /// Interval of those copies \[ns\]. Default 1 ms.
    pub halt_repeat_ns: u64,
    /// A joint that faults reports at once, so its fault precedes the
    /// status frame's delivery by about one frame time; the `Halt` names
    /// that instant, which the other joints join \[ns\]. Default 0.1 ms.
    pub fault_report_ns: u64,
    /// The joints' path-stop profile (see [`PathStop`]).
    pub path_stop: PathStop,
    /// A joint brakes when the stream ahead of it covers less than a path
    /// stop plus this margin \[ns\]; the master foresees the underrun at the
    /// same instant ([`crate::Event::UnderrunForeseen`]). Default 2 ms (the
    /// interpreter's margin).
    pub underrun_margin_ns: u64,
    /// The source byte of the master's emergency stop frames. Default 0xFF.
    pub node: u8,
}

impl Default for MasterConfig {
    fn default() -> Self {
        Self {
            link: Link::default(),
            lead_ns: 300_000_000,
            ack_timeout_ns: 20_000_000,
            window: 4,
            sync_period_ns: 100_000_000,
            sync_settle: 16,
            sync_period_max_ns: 1_000_000_000,
            control_repeats: 2,
            control_repeat_ns: 20_000_000,
            control_refresh_ns: 1_000_000_000,
            control_refresh_offset_ns: 500_000,
            halt_repeats: 3,
            halt_repeat_ns: 1_000_000,
            fault_report_ns: 100_000,
            path_stop: PathStop::default(),
            underrun_margin_ns: 2_000_000,
            node: 0xFF,
        }
    }
}

impl MasterConfig {
    /// Whether every parameter is usable: positive periods, a window of at
    /// least one frame, a finite positive stop profile.
    pub fn is_valid(&self) -> bool {
        let ps = self.path_stop;
        self.sync_period_ns > 0
            && self.sync_period_max_ns >= self.sync_period_ns
            && self.window > 0
            && self.ack_timeout_ns > 0
            && self.control_refresh_ns > 0
            && self.control_refresh_offset_ns < self.sync_period_ns
            && ps.accel.is_finite()
            && ps.jerk.is_finite()
            && ps.accel > 0.0
            && ps.jerk > 0.0
    }
}
