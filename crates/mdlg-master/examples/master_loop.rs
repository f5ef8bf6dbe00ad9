//! The whole control loop on one screen: an `mdlg_master::Master` and six
//! `joint_sim::Interpreter`s exchange frames through a plain in-memory
//! queue (one frame after the other at the bus's bit rates, no arbitration,
//! no loss: no bus emulator), at a 1 kHz servo tick. Swap the queue for
//! your CAN driver and the interpreters for your drives.
//!
//! `cargo run --release --example master_loop` (from the workspace root)

use std::collections::VecDeque;

use joint_sim::{Config, Feedback, Interpreter, Mode};
use mdlg_core::encoder::EncoderParams;
use mdlg_core::Trajectory;
use mdlg_master::{Master, MasterConfig};
use mdlg_wire::FdFrame;

const TICK_NS: u64 = 1_000_000;

/// Frames in flight to the joints: each goes out when the last has ended
/// and arrives at the end of its frame plus the receiver's delay, the
/// latency the master stamps its time syncs with.
struct Wire {
    link: mdlg_master::Link,
    free_ns: u64,
    frames: VecDeque<(u64, FdFrame)>,
}

impl Wire {
    fn send(&mut self, at_ns: u64, f: FdFrame) {
        let start = self.free_ns.max(at_ns + self.link.tx_delay_ns);
        self.free_ns = start + self.link.phy.frame_ns(&f).unwrap_or(0);
        let arrive = self.free_ns - self.link.phy.nominal_ns(3) + self.link.rx_delay_ns;
        self.frames.push_back((arrive, f));
    }

    fn recv(&mut self, now_ns: u64) -> Option<(u64, FdFrame)> {
        if self.frames.front()?.0 <= now_ns {
            self.frames.pop_front()
        } else {
            None
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A 2 s point-to-point move of six joints (cosine blend), 1 ms samples.
    let goal = [0.8, -0.5, 0.6, 1.2, -0.9, 0.4];
    let t: Vec<f64> = (0..=2000).map(|k| k as f64 * 1e-3).collect();
    let blend = |t: f64| 0.5 * (1.0 - (std::f64::consts::PI * t / 2.0).cos());
    let q: Vec<Vec<f64>> = goal
        .iter()
        .map(|g| t.iter().map(|&t| g * blend(t)).collect())
        .collect();
    let traj = Trajectory::new(t, q)?;
    let tol = 1e-5;

    let mut master = Master::new(MasterConfig::default(), 6)?;
    let start_ns = 100_000_000; // stream time 0 plays 100 ms from now
    let enc = master.play(
        &traj,
        &EncoderParams {
            tol,
            ..EncoderParams::default()
        },
        start_ns,
    )?;
    println!(
        "encoded: {} rows, {} segment frames",
        enc.rows.len(),
        master.segment_frames().len()
    );
    let mut joints: Vec<Interpreter<64>> = (0..6)
        .map(|j| {
            Interpreter::new(Config {
                joint: j,
                ..Config::default()
            })
        })
        .collect();

    // The "bus": master → joints, and the joints' status frames back.
    let mut down = Wire {
        link: master.config().link,
        free_ns: 0,
        frames: VecDeque::new(),
    };
    let mut up: VecDeque<FdFrame> = VecDeque::new();
    let mut err_max = 0.0f64;
    let end_ns = start_ns + 2_400_000_000;
    for now in (0..=end_ns).step_by(TICK_NS as usize) {
        // Master: what is due goes out.
        while let Some(tx) = master.poll_transmit(now) {
            down.send(tx.at_ns, tx.frame);
        }
        // Joints: frames that arrived, then one servo tick each.
        while let Some((at, f)) = down.recv(now) {
            for j in &mut joints {
                let _ = j.on_frame(&f, at); // a refused frame changes nothing
            }
        }
        let ts = (now as f64 - start_ns as f64) * 1e-9;
        for (i, j) in joints.iter_mut().enumerate() {
            let r = j.reference();
            let fb = Feedback {
                position: r.p,
                ..Feedback::default()
            };
            let tick = j.tick(now, Some(fb));
            if (0.0..=2.0).contains(&ts) {
                let k = (ts * 1e3).round() as usize;
                err_max = err_max.max((tick.reference.p - traj.joint(i)[k]).abs());
            }
            if let Some(s) = tick.status {
                up.push_back(s);
            }
        }
        // Master: status frames (acknowledgements, faults), then timers.
        while let Some(f) = up.pop_front() {
            let _ = master.on_frame(now, &f);
        }
        master.handle_timeout(now);
        while let Some(tx) = master.poll_transmit(now) {
            down.send(tx.at_ns, tx.frame);
        }
        while let Some(e) = master.poll_event() {
            println!("{:8.3} s  {e:?}", now as f64 * 1e-9);
        }
    }
    for (i, j) in joints.iter().enumerate() {
        println!(
            "joint {}: {:?}, at {:+.6} rad (goal {:+.6}), acknowledged {} frames",
            i + 1,
            j.mode(),
            j.reference().p,
            goal[i],
            master.acknowledged()[i]
        );
    }
    let s = master.stats();
    println!(
        "played within {err_max:.2e} rad of the trajectory (tol {tol:e}); master sent {} frames: {} segment, {} resent, {} syncs, {} control",
        s.frames_sent, s.segment_frames, s.retransmissions, s.time_syncs, s.controls
    );
    if !joints.iter().all(|j| j.mode() == Mode::Finished) {
        return Err("a joint did not finish".into());
    }
    if err_max > tol * 1.001 {
        return Err(format!("reference error {err_max} above tol").into());
    }
    Ok(())
}
