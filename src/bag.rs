//! ROS 2 bags in and out without a ROS install: joint trajectories read
//! from `sensor_msgs/msg/JointState` or `trajectory_msgs/msg/JointTrajectory`
//! messages in an MCAP file (rosbag2's default storage since Iron), and a
//! rebuilt trajectory written back as `JointState` messages that Foxglove
//! and `ros2 bag play` replay. Messages are CDR (the `cdr` crate over
//! serde); chunks may be uncompressed or zstd-compressed (rosbag2's
//! presets).
//!
//! # Rules
//! - **Joints**: the names given ([`ReadOptions::joints`]), or the first
//!   message's names in its order. Every message is looked up by name, so a
//!   message may list the joints in another order. A message that names
//!   none of them is skipped and counted ([`BagTrajectory::skipped`]: another
//!   device publishing on the same topic, a gripper say); one that names
//!   some but not all is an error ([`BagError::MissingJoint`]), and so is a
//!   name listed twice.
//! - **Positions**: one per name. An empty `position` array (a
//!   velocity-only publisher) or one of another length is an error.
//! - **Times**: `JointState` samples are at their header stamps;
//!   `JointTrajectory` points at the header stamp plus `time_from_start`
//!   (a zero stamp, "start now", leaves `time_from_start`). Times must
//!   strictly increase in file order: a stamp that repeats or goes back is
//!   [`BagError::TimeNotIncreasing`], never reordered or dropped. Times are
//!   taken relative to the first sample in integer nanoseconds, so epoch
//!   stamps lose no precision.
//! - **Resampling** ([`ReadOptions::resample`], off by default) puts the
//!   samples on a uniform grid at the median stamp period by linear
//!   interpolation; the encoder's tolerance then holds against the
//!   resampled samples.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mdlg_core::{Trajectory, TrajectoryError};
use serde::{Deserialize, Serialize};

/// The message type names this module reads.
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
/// See [`JOINT_STATE`].
pub const JOINT_TRAJECTORY: &str = "trajectory_msgs/msg/JointTrajectory";

/// Why a bag could not be read as a joint trajectory.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// Not a readable MCAP file (bad magic, truncated, corrupt chunk).
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    /// No channel with the topic asked for (or, with no topic given, not
    /// exactly one joint topic).
    #[error("{wanted}; the bag's topics: {}", list(.available))]
    NoTopic {
        /// What was asked for.
        wanted: String,
        /// `(topic, message type)` of every channel in the bag.
        available: Vec<(String, String)>,
    },
    /// The topic carries another message type or encoding.
    #[error("topic {topic} carries {schema} ({encoding}): expected {JOINT_STATE} or {JOINT_TRAJECTORY} in cdr")]
    UnsupportedType {
        /// Topic.
        topic: String,
        /// Its schema name.
        schema: String,
        /// Its message encoding.
        encoding: String,
    },
    /// A message's bytes are not valid CDR for its type.
    #[error("message {message} on the topic: not a valid {schema}: {reason}")]
    Cdr {
        /// Index of the message on the topic, from 0.
        message: usize,
        /// Its type.
        schema: &'static str,
        /// What the CDR decoder said.
        reason: String,
    },
    /// A joint asked for (or named by the first message) is missing from a
    /// message that names some of the others.
    #[error("message {message} (point {point}): has no joint named {name:?}")]
    MissingJoint {
        /// Message index on the topic.
        message: usize,
        /// Point index (0 for `JointState`).
        point: usize,
        /// The joint.
        name: String,
    },
    /// A name appears twice in one message, or in `--joints`.
    #[error("message {message}: joint {name:?} is listed twice")]
    DuplicateJoint {
        /// Message index on the topic (0 for the names asked for).
        message: usize,
        /// The name.
        name: String,
    },
    /// Positions missing or not one per name.
    #[error("message {message} (point {point}): {found} positions for {names} names")]
    Positions {
        /// Message index on the topic.
        message: usize,
        /// Point index (0 for `JointState`).
        point: usize,
        /// Positions found.
        found: usize,
        /// Names in the message.
        names: usize,
    },
    /// A stamp with `nanosec` ≥ 10⁹, or one past ±292 years.
    #[error("message {message} (point {point}): invalid time {sec} s + {nanosec} ns")]
    BadStamp {
        /// Message index on the topic.
        message: usize,
        /// Point index.
        point: usize,
        /// Seconds.
        sec: i32,
        /// Nanoseconds.
        nanosec: u32,
    },
    /// A sample time at or before the previous one.
    #[error("message {message} (point {point}): time {t_ns} ns does not follow {prev_ns} ns (stamps must increase)")]
    TimeNotIncreasing {
        /// Message index on the topic.
        message: usize,
        /// Point index.
        point: usize,
        /// Its time \[ns\].
        t_ns: i64,
        /// The previous sample's \[ns\].
        prev_ns: i64,
    },
    /// The samples do not make a trajectory (too few, a NaN position).
    #[error("the samples are not a trajectory: {0}")]
    Trajectory(#[from] TrajectoryError),
}

fn list(v: &[(String, String)]) -> String {
    if v.is_empty() {
        return "none".into();
    }
    v.iter()
        .map(|(t, s)| format!("{t} ({s})"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What to read from a bag.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// The topic; `None`: the bag's only `JointState` or `JointTrajectory`
    /// topic.
    pub topic: Option<String>,
    /// Joints to read, by name, in this order; `None`: the first message's.
    pub joints: Option<Vec<String>>,
    /// Put the samples on a uniform grid at the median period.
    pub resample: bool,
}

/// A joint trajectory read from a bag.
#[derive(Debug, Clone)]
pub struct BagTrajectory {
    /// The topic read.
    pub topic: String,
    /// Its message type ([`JOINT_STATE`] or [`JOINT_TRAJECTORY`]).
    pub message_type: &'static str,
    /// Joint names, in the trajectory's column order.
    pub names: Vec<String>,
    /// Time of the first sample \[ns since the epoch, or the bag's clock\];
    /// the trajectory's times are relative to it.
    pub t0_ns: i64,
    /// The samples, times from 0 \[s\].
    pub traj: Trajectory,
    /// Messages skipped because they named none of the joints.
    pub skipped: usize,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct JointTrajectoryPoint {
    positions: Vec<f64>,
    velocities: Vec<f64>,
    accelerations: Vec<f64>,
    effort: Vec<f64>,
    time_from_start: Time,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct JointTrajectory {
    header: Header,
    joint_names: Vec<String>,
    points: Vec<JointTrajectoryPoint>,
}

/// The `ros2msg` schema text of `sensor_msgs/msg/JointState` with its
/// dependencies, as rosbag2 stores it (the fixture's script writes with the
/// same file).
const JOINT_STATE_SCHEMA: &str =
    include_str!("../assets/bags/schemas/sensor_msgs-msg-JointState.msg");

/// One message's samples: `(time, names, positions)` per point.
type Points<'a> = Vec<(Time, Time, &'a [String], &'a [f64])>;

/// Largest record or decompressed chunk accepted \[bytes\] (rosbag2 writes
/// chunks of about 1 MiB). `mcap` 0.26's `MessageStream` sets no limit and
/// reserves whatever length a record claims, so a corrupt length inside a
/// chunk asks for exabytes and aborts; [`read`] reads with this limit.
pub const CHUNK_LIMIT: u64 = 1 << 30;

/// The bag's messages in file order, read with [`CHUNK_LIMIT`].
fn messages(bytes: &[u8]) -> impl Iterator<Item = mcap::McapResult<mcap::Message<'static>>> + '_ {
    let opts = mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(CHUNK_LIMIT as usize);
    mcap::io::MessageReader::new_with_options(std::io::Cursor::new(bytes), opts)
}

/// Reads a joint trajectory from an MCAP file's bytes (see the module's
/// rules).
pub fn read(bytes: &[u8], opts: &ReadOptions) -> Result<BagTrajectory, BagError> {
    let (topic, message_type) = pick_topic(bytes, opts.topic.as_deref())?;
    let mut names: Option<Vec<String>> = opts.joints.clone();
    if let Some(n) = &names {
        check_unique(n, 0)?;
    }
    let mut times: Vec<i64> = Vec::new();
    let mut cols: Vec<Vec<f64>> = Vec::new();
    let mut skipped = 0usize;
    let mut index = 0usize;
    for m in messages(bytes) {
        let m = m?;
        if m.channel.topic != topic {
            continue;
        }
        let message = index;
        index += 1;
        let (state, traj);
        let points: Points<'_> = if message_type == JOINT_STATE {
            state = de::<JointState>(&m.data, message, JOINT_STATE)?;
            let s = &state;
            vec![(
                s.header.stamp,
                Time::default(),
                &s.name[..],
                &s.position[..],
            )]
        } else {
            traj = de::<JointTrajectory>(&m.data, message, JOINT_TRAJECTORY)?;
            traj.points
                .iter()
                .map(|p| {
                    (
                        traj.header.stamp,
                        p.time_from_start,
                        &traj.joint_names[..],
                        &p.positions[..],
                    )
                })
                .collect()
        };
        for (point, (stamp, offset, msg_names, pos)) in points.into_iter().enumerate() {
            check_unique(msg_names, message)?;
            let wanted = names.get_or_insert_with(|| msg_names.to_vec());
            if cols.is_empty() {
                cols = vec![Vec::new(); wanted.len()];
            }
            // Where each wanted joint sits in this message.
            let at: Vec<Option<usize>> = wanted
                .iter()
                .map(|w| msg_names.iter().position(|n| n == w))
                .collect();
            if at.iter().all(Option::is_none) {
                skipped += 1;
                continue;
            }
            if let Some(k) = at.iter().position(Option::is_none) {
                return Err(BagError::MissingJoint {
                    message,
                    point,
                    name: wanted[k].clone(),
                });
            }
            if pos.len() != msg_names.len() {
                return Err(BagError::Positions {
                    message,
                    point,
                    found: pos.len(),
                    names: msg_names.len(),
                });
            }
            let t = nanos(stamp, message, point)? + nanos(offset, message, point)?;
            if let Some(&prev_ns) = times.last() {
                if t <= prev_ns {
                    return Err(BagError::TimeNotIncreasing {
                        message,
                        point,
                        t_ns: t,
                        prev_ns,
                    });
                }
            }
            times.push(t);
            for (col, k) in cols.iter_mut().zip(&at) {
                col.push(pos[k.unwrap_or(0)]);
            }
        }
    }
    let names = names.unwrap_or_default();
    let t0_ns = times.first().copied().unwrap_or(0);
    let (t, q) = if opts.resample {
        resample(&times, &cols)
    } else {
        let t = times.iter().map(|&x| (x - t0_ns) as f64 * 1e-9).collect();
        (t, cols)
    };
    Ok(BagTrajectory {
        topic,
        message_type,
        names,
        t0_ns,
        traj: Trajectory::new(t, q)?,
        skipped,
    })
}

/// The topic to read and its message type.
fn pick_topic(bytes: &[u8], topic: Option<&str>) -> Result<(String, &'static str), BagError> {
    let summary = mcap::Summary::read(bytes)?;
    let mut channels: Vec<(String, String, String)> = Vec::new();
    match summary {
        Some(s) => {
            for c in s.channels.values() {
                let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                channels.push((c.topic.clone(), schema, c.message_encoding.clone()));
            }
        }
        // No summary section (a bag cut short while recording): the
        // channels as the messages name them.
        None => {
            for m in messages(bytes) {
                let c = m?.channel;
                if !channels.iter().any(|(t, _, _)| *t == c.topic) {
                    let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                    channels.push((c.topic.clone(), schema, c.message_encoding.clone()));
                }
            }
        }
    }
    channels.sort();
    let available: Vec<(String, String)> = channels
        .iter()
        .map(|(t, s, _)| (t.clone(), s.clone()))
        .collect();
    let is_joint = |s: &str| s == JOINT_STATE || s == JOINT_TRAJECTORY;
    let chosen = match topic {
        Some(t) => channels
            .iter()
            .find(|(ct, _, _)| ct == t)
            .ok_or_else(|| BagError::NoTopic {
                wanted: format!("no topic {t}"),
                available: available.clone(),
            })?,
        None => {
            let joint: Vec<_> = channels.iter().filter(|(_, s, _)| is_joint(s)).collect();
            match joint[..] {
                [one] => one,
                _ => {
                    return Err(BagError::NoTopic {
                        wanted: format!("{} joint topics: name one with --topic", joint.len()),
                        available,
                    })
                }
            }
        }
    };
    let (t, schema, encoding) = chosen;
    let kind = match schema.as_str() {
        JOINT_STATE => JOINT_STATE,
        JOINT_TRAJECTORY => JOINT_TRAJECTORY,
        _ => "",
    };
    if kind.is_empty() || encoding != "cdr" {
        return Err(BagError::UnsupportedType {
            topic: t.clone(),
            schema: schema.clone(),
            encoding: encoding.clone(),
        });
    }
    Ok((t.clone(), kind))
}

fn de<'a, T: Deserialize<'a>>(
    data: &[u8],
    message: usize,
    schema: &'static str,
) -> Result<T, BagError> {
    let err = |reason: String| BagError::Cdr {
        message,
        schema,
        reason,
    };
    let shape: &[Field] = if schema == JOINT_STATE {
        &JOINT_STATE_SHAPE
    } else {
        &JOINT_TRAJECTORY_SHAPE
    };
    lengths_fit(data, shape).map_err(|e| err(e.into()))?;
    cdr::deserialize_from(data, cdr::Bounded(data.len() as u64)).map_err(|e| err(e.to_string()))
}

/// The shape of a CDR message, for [`lengths_fit`].
#[derive(Debug, Clone, Copy)]
enum Field {
    /// `builtin_interfaces/Time` or `Duration`: two 4-byte integers.
    Time,
    /// A string.
    Str,
    /// `string[]`.
    StrSeq,
    /// `float64[]`.
    F64Seq,
    /// A sequence of `JointTrajectoryPoint`s.
    PointSeq,
}

const HEADER: [Field; 2] = [Field::Time, Field::Str];
const JOINT_STATE_SHAPE: [Field; 6] = [
    HEADER[0],
    HEADER[1],
    Field::StrSeq,
    Field::F64Seq,
    Field::F64Seq,
    Field::F64Seq,
];
const JOINT_TRAJECTORY_SHAPE: [Field; 4] = [HEADER[0], HEADER[1], Field::StrSeq, Field::PointSeq];
const POINT_SHAPE: [Field; 5] = [
    Field::F64Seq,
    Field::F64Seq,
    Field::F64Seq,
    Field::F64Seq,
    Field::Time,
];

/// Checks that every string and sequence length in `data` fits in the
/// bytes that follow it, before serde sees the message: the `cdr` crate
/// (0.2.4) sizes a string's buffer from its length field before checking
/// the length against anything, so a corrupt length would ask for up to
/// 4 GiB.
fn lengths_fit(data: &[u8], shape: &[Field]) -> Result<(), &'static str> {
    struct Walk<'a> {
        body: &'a [u8],
        pos: usize,
        le: bool,
    }
    impl Walk<'_> {
        fn align(&mut self, n: usize) {
            self.pos = self.pos.div_ceil(n) * n;
        }
        fn left(&self) -> usize {
            self.body.len().saturating_sub(self.pos)
        }
        fn u32(&mut self) -> Result<usize, &'static str> {
            self.align(4);
            let b = self
                .body
                .get(self.pos..self.pos + 4)
                .ok_or("the message ends inside a length or a time")?;
            let b = [b[0], b[1], b[2], b[3]];
            self.pos += 4;
            Ok(if self.le {
                u32::from_le_bytes(b)
            } else {
                u32::from_be_bytes(b)
            } as usize)
        }
        fn skip(&mut self, n: usize) -> Result<(), &'static str> {
            if n > self.left() {
                return Err("a string or sequence claims more bytes than the message holds");
            }
            self.pos += n;
            Ok(())
        }
        fn fields(&mut self, shape: &[Field]) -> Result<(), &'static str> {
            for f in shape {
                match f {
                    Field::Time => {
                        self.u32()?;
                        self.u32()?;
                    }
                    Field::Str => {
                        let n = self.u32()?;
                        self.skip(n)?;
                    }
                    Field::StrSeq => {
                        let count = self.u32()?;
                        self.skip(0)?;
                        if count > self.left() / 4 {
                            return Err("a name list claims more names than the message holds");
                        }
                        for _ in 0..count {
                            let n = self.u32()?;
                            self.skip(n)?;
                        }
                    }
                    Field::F64Seq => {
                        let count = self.u32()?;
                        if count > 0 {
                            self.align(8);
                        }
                        self.skip(count.saturating_mul(8))?;
                    }
                    Field::PointSeq => {
                        let count = self.u32()?;
                        if count > self.left() / 16 {
                            return Err("a point list claims more points than the message holds");
                        }
                        for _ in 0..count {
                            self.fields(&POINT_SHAPE)?;
                        }
                    }
                }
            }
            Ok(())
        }
    }
    let (head, body) = data
        .split_at_checked(4)
        .ok_or("shorter than the CDR encapsulation header")?;
    Walk {
        body,
        pos: 0,
        le: head[1] & 1 == 1,
    }
    .fields(shape)
}

fn check_unique(names: &[String], message: usize) -> Result<(), BagError> {
    for (k, n) in names.iter().enumerate() {
        if names[..k].contains(n) {
            return Err(BagError::DuplicateJoint {
                message,
                name: n.clone(),
            });
        }
    }
    Ok(())
}

fn nanos(t: Time, message: usize, point: usize) -> Result<i64, BagError> {
    if t.nanosec >= 1_000_000_000 {
        return Err(BagError::BadStamp {
            message,
            point,
            sec: t.sec,
            nanosec: t.nanosec,
        });
    }
    Ok(i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec))
}

/// Linear interpolation onto a uniform grid at the median period, from the
/// first stamp to the last one the grid reaches.
fn resample(times: &[i64], cols: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut gaps: Vec<i64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    if gaps.is_empty() {
        let t = times.iter().map(|_| 0.0).collect();
        return (t, cols.to_vec());
    }
    gaps.sort_unstable();
    let period = gaps[gaps.len() / 2];
    let (t0, span) = (times[0], times[times.len() - 1] - times[0]);
    let n = usize::try_from(span / period).unwrap_or(0) + 1;
    let mut t = Vec::with_capacity(n);
    let mut q = vec![Vec::with_capacity(n); cols.len()];
    let mut k = 0usize;
    for i in 0..n {
        let at = t0 + i as i64 * period;
        while k + 2 < times.len() && times[k + 1] <= at {
            k += 1;
        }
        let (a, b) = (times[k], times[k + 1]);
        let w = (at - a) as f64 / (b - a) as f64;
        t.push((at - t0) as f64 * 1e-9);
        for (out, col) in q.iter_mut().zip(cols) {
            out.push(col[k] + w * (col[k + 1] - col[k]));
        }
    }
    (t, q)
}

/// Writes `q` (`q[j][k]`: joint `j` at `times[k]` s after `t0_ns`) as
/// `sensor_msgs/msg/JointState` messages on `topic`, one per sample,
/// stamped and logged at `t0_ns + times[k]` (clamped at 0: MCAP's log
/// times are unsigned). Velocities and efforts are left empty.
pub fn write_joint_states<W: Write + Seek>(
    out: W,
    topic: &str,
    names: &[String],
    t0_ns: i64,
    times: &[f64],
    q: &[Vec<f64>],
) -> anyhow::Result<()> {
    let mut w = mcap::WriteOptions::new().profile("ros2").create(out)?;
    let sid = w.add_schema(JOINT_STATE, "ros2msg", JOINT_STATE_SCHEMA.as_bytes())?;
    let cid = w.add_channel(sid, topic, "cdr", &BTreeMap::new())?;
    for (k, &tk) in times.iter().enumerate() {
        let ns = (t0_ns + (tk * 1e9).round() as i64).max(0);
        let msg = JointState {
            header: Header {
                stamp: Time {
                    sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
                    nanosec: (ns % 1_000_000_000) as u32,
                },
                frame_id: String::new(),
            },
            name: names.to_vec(),
            position: q.iter().map(|c| c[k]).collect(),
            velocity: Vec::new(),
            effort: Vec::new(),
        };
        let data = cdr::serialize::<_, _, cdr::CdrLe>(&msg, cdr::Infinite)?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k as u32,
                log_time: ns as u64,
                publish_time: ns as u64,
            },
            &data,
        )?;
    }
    w.finish()?;
    Ok(())
}

/// Whether `bytes` start with the MCAP magic.
pub fn is_mcap(bytes: &[u8]) -> bool {
    bytes.starts_with(b"\x89MCAP0\r\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bag with one JointState topic holding `msgs`, and a
    /// `std_msgs/msg/String` topic.
    fn bag(msgs: &[JointState], raw: &[Vec<u8>]) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut w = mcap::Writer::new(&mut out).unwrap();
        let sid = w
            .add_schema(JOINT_STATE, "ros2msg", JOINT_STATE_SCHEMA.as_bytes())
            .unwrap();
        let cid = w.add_channel(sid, "/js", "cdr", &BTreeMap::new()).unwrap();
        let other = w
            .add_schema("std_msgs/msg/String", "ros2msg", b"string data")
            .unwrap();
        let oc = w
            .add_channel(other, "/chatter", "cdr", &BTreeMap::new())
            .unwrap();
        let mut put = |c: u16, k: usize, data: &[u8]| {
            let h = mcap::records::MessageHeader {
                channel_id: c,
                sequence: k as u32,
                log_time: k as u64,
                publish_time: k as u64,
            };
            w.write_to_known_channel(&h, data).unwrap();
        };
        for (k, m) in msgs.iter().enumerate() {
            put(
                cid,
                k,
                &cdr::serialize::<_, _, cdr::CdrLe>(m, cdr::Infinite).unwrap(),
            );
        }
        for (k, r) in raw.iter().enumerate() {
            put(cid, msgs.len() + k, r);
        }
        put(oc, 0, &[0, 1, 0, 0, 1, 0, 0, 0, 0]);
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    fn state(ms: u32, names: &[&str], pos: &[f64]) -> JointState {
        JointState {
            header: Header {
                stamp: Time {
                    sec: 100,
                    nanosec: ms * 1_000_000,
                },
                frame_id: "base".into(),
            },
            name: names.iter().map(|s| s.to_string()).collect(),
            position: pos.to_vec(),
            ..JointState::default()
        }
    }

    fn ok_msgs() -> Vec<JointState> {
        (0..5)
            .map(|k| state(k * 2, &["a", "b"], &[0.1 * f64::from(k), -0.2]))
            .collect()
    }

    fn read_js(b: &[u8]) -> Result<BagTrajectory, BagError> {
        read(
            b,
            &ReadOptions {
                topic: Some("/js".into()),
                ..ReadOptions::default()
            },
        )
    }

    #[test]
    fn a_plain_topic_reads_with_stamps_from_the_first() {
        let t = read_js(&bag(&ok_msgs(), &[])).unwrap();
        assert_eq!(t.names, ["a", "b"]);
        assert_eq!(t.t0_ns, 100_000_000_000);
        assert_eq!(t.traj.times(), [0.0, 0.002, 0.004, 0.006, 0.008]);
        assert_eq!(t.traj.joint(0)[3], 0.30000000000000004);
        // Without --topic, the one joint topic is chosen.
        let t = read(&bag(&ok_msgs(), &[]), &ReadOptions::default()).unwrap();
        assert_eq!(t.topic, "/js");
    }

    #[test]
    fn each_rule_breach_is_its_typed_error() {
        let mut m = ok_msgs();
        m[2] = state(4, &["a"], &[0.2]);
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::MissingJoint { message: 2, ref name, .. }) if name == "b"
        ));
        let mut m = ok_msgs();
        m[1].position.clear();
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::Positions {
                message: 1,
                found: 0,
                names: 2,
                ..
            })
        ));
        let mut m = ok_msgs();
        m[3].header.stamp = m[2].header.stamp;
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::TimeNotIncreasing { message: 3, .. })
        ));
        let mut m = ok_msgs();
        m[4].header.stamp.nanosec = 2_000_000_000;
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::BadStamp { .. })
        ));
        let mut m = ok_msgs();
        m[0].name = vec!["a".into(), "a".into()];
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::DuplicateJoint { message: 0, .. })
        ));
        let other = read(
            &bag(&ok_msgs(), &[]),
            &ReadOptions {
                topic: Some("/chatter".into()),
                ..ReadOptions::default()
            },
        );
        assert!(matches!(other, Err(BagError::UnsupportedType { .. })));
        let m = vec![
            state(0, &["a"], &[f64::NAN]),
            state(1, &["a"], &[0.0]),
            state(2, &["a"], &[0.0]),
        ];
        assert!(matches!(
            read_js(&bag(&m, &[])),
            Err(BagError::Trajectory(_))
        ));
    }

    #[test]
    fn a_reordered_message_is_read_by_name() {
        let mut m = ok_msgs();
        m[2] = state(4, &["b", "a"], &[-0.2, 0.2]);
        let t = read_js(&bag(&m, &[])).unwrap();
        assert_eq!(t.traj.joint(0)[2], 0.2);
        assert_eq!(t.traj.joint(1)[2], -0.2);
    }

    #[test]
    fn corrupt_lengths_are_refused_before_serde_allocates() {
        let good =
            cdr::serialize::<_, _, cdr::CdrLe>(&state(20, &["a", "b"], &[0.0, 0.0]), cdr::Infinite)
                .unwrap();
        // Body: stamp at 4..12, frame_id ("base") at 12..21, the name count
        // at 24 (aligned to 4).
        let mut huge = good.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        let mut names = good.clone();
        names[24..28].copy_from_slice(&0x4000_0000u32.to_le_bytes());
        for (raw, what) in [
            (huge, "claims more bytes"),
            (names, "more names"),
            (good[..26].to_vec(), "ends inside"),
        ] {
            let e = read_js(&bag(&ok_msgs(), &[raw])).unwrap_err();
            assert!(matches!(e, BagError::Cdr { message: 5, .. }), "{e}");
            assert!(e.to_string().contains(what), "{e}");
        }
    }

    #[test]
    fn written_states_read_back_exactly() {
        let times = [0.0, 0.001, 0.0025, 0.004];
        let q = vec![vec![0.1, 0.2, 0.3, 0.4], vec![-1.0, -1.5, -2.0, -2.5]];
        let names = vec!["x".to_string(), "y".to_string()];
        let mut out = std::io::Cursor::new(Vec::new());
        write_joint_states(
            &mut out,
            "/joint_states",
            &names,
            1_700_000_000_123_456_789,
            &times,
            &q,
        )
        .unwrap();
        let t = read(&out.into_inner(), &ReadOptions::default()).unwrap();
        assert_eq!(t.names, names);
        assert_eq!(t.t0_ns, 1_700_000_000_123_456_789);
        assert_eq!(t.traj.times(), times);
        assert_eq!(t.traj.joint(1), q[1]);
    }
}
