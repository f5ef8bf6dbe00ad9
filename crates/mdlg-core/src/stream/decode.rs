//! From blocks to segments: [`block_segment`] (one block from a joint's
//! state), [`predict`] (a predicted joint's base), and [`StreamDecoder`],
//! which carries each joint's end state into its next segment.

use super::config::scaled;
use super::{
    member_iter, Block, LearnedAtoms, Predictors, ProfileBlock, Row, Schedule, StartRecord,
    StreamConfig, StreamError, MAX_COEF_MAGNITUDE, MAX_JOINTS, MAX_STEP_EXP, MAX_WARP,
};
use crate::poly::{JerkProfile, Law, Segment, State, MAX_COEFS, MAX_PHASES};

/// The segment a jerk-profile block describes over `ticks` ticks from the
/// joint's current state: its own `J`, or `prev`, the `J` of the joint's
/// previous profile block.
pub fn profile_segment(
    cfg: &StreamConfig,
    pb: &ProfileBlock,
    prev: Option<f32>,
    ticks: u32,
    (t0, dur): (f64, f64),
    start: State,
) -> Result<Segment, StreamError> {
    let jerk = match pb.jerk {
        Some(b) => f32::from_bits(b),
        None => prev.ok_or(StreamError::NoJerk)?,
    };
    if !(pb.fits(ticks) && jerk.is_finite() && jerk > 0.0) {
        return Err(StreamError::BadProfile);
    }
    let mut pr = JerkProfile {
        jerk,
        n: pb.n,
        dir: pb.dir,
        start: [0; MAX_PHASES],
        ticks,
    };
    let (mut at, unit) = (0u32, pb.unit());
    for i in 1..usize::from(pb.n) {
        // Below ticks · PHASE_UNIT < 2³² (`fits`).
        at += pb.len[i - 1] * unit;
        pr.start[i] = at;
    }
    let mut seg = Segment::hold(t0, dur, start, cfg.cont);
    seg.profile = Some(pr);
    Ok(seg)
}

/// The `J` a member's profile block runs on, given the joint's last.
fn next_jerk(b: &Block, last: Option<f32>) -> Result<Option<f32>, StreamError> {
    match b.profile {
        None => Ok(last),
        Some(ProfileBlock {
            jerk: Some(bits), ..
        }) => Ok(Some(f32::from_bits(bits))),
        Some(_) => last.map(Some).ok_or(StreamError::NoJerk),
    }
}

/// Builds the segment a block describes, from the joint's current state.
/// An atom block's terms are expanded into bubble coefficients with
/// `atoms` (the caller checks that it holds the stream's atoms; without
/// them an atom block's terms count as zero). `law` is the row's time law
/// (ignored in streams without laws).
pub fn block_segment(
    cfg: &StreamConfig,
    b: &Block,
    atoms: Option<&LearnedAtoms>,
    law: Option<&Law>,
    (t0, dur): (f64, f64),
    start: State,
) -> Segment {
    let mut seg = Segment::hold(t0, dur, start, cfg.cont);
    let law = law.filter(|_| cfg.laws && b.n > 0);
    if let Some(l) = law {
        seg.law = Some(*l);
    } else if b.n > 0 && cfg.warps {
        seg.warp = f64::from(b.warp.clamp(-MAX_WARP, MAX_WARP)) / 8.0;
    }
    let n = usize::from(b.n).min(MAX_COEFS);
    let r = cfg.cont.order();
    if b.atoms && n > r + 1 {
        for i in 0..=r {
            seg.c[i] = cfg.steps(b.z[i], b.s);
        }
        seg.n = r + 1;
        if let Some(a) = atoms {
            let m = (n - r - 1).min(usize::from(a.k));
            for (ai, &z) in a.coef[..m].iter().zip(&b.z[r + 1..]) {
                let zq = cfg.steps(z, b.s);
                for (i, &v) in ai.iter().enumerate() {
                    seg.c[r + 1 + i] += zq * v;
                }
            }
            seg.n = r + 1 + super::ATOM_BUBBLES;
        }
        return seg;
    }
    seg.n = n;
    for i in 0..seg.n {
        seg.c[i] = cfg.steps(b.z[i], b.s);
    }
    seg
}

/// Adds joint `j`'s prediction to its segment: the weighted coefficients
/// of its predictors' segments `segs[m]` (this row's), on their warp or law.
pub fn predict(seg: &mut Segment, pred: &Predictors, j: usize, segs: &[Segment]) {
    predict_with(seg, pred, j, |m| segs[m]);
}

/// [`predict`] with each predictor's segment from `seg_of(m)` (only its
/// coefficients, warp and law are read).
fn predict_with(seg: &mut Segment, pred: &Predictors, j: usize, seg_of: impl Fn(usize) -> Segment) {
    let mut first = true;
    for m in member_iter(pred.of(j), MAX_JOINTS as u8) {
        let (w, sm) = (pred.weight(j, m), seg_of(m));
        if first {
            seg.warp = sm.warp;
            seg.law = sm.law;
            first = false;
        }
        let n = sm.n.min(MAX_COEFS);
        // Weights are ±1 (or 0): `c ± x` is `c + w·x` exactly, without the
        // multiplication (software f64 on a drive's MCU).
        for i in 0..n {
            if w > 0.0 {
                seg.c[i] += sm.c[i];
            } else if w < 0.0 {
                seg.c[i] -= sm.c[i];
            } else {
                seg.c[i] += w * sm.c[i];
            }
        }
        seg.n = seg.n.max(n);
    }
}

/// The atoms a row of a stream with configuration `cfg` is decoded with:
/// `atoms` if they are the stream's (its tag and continuity), else none;
/// an error if a block of the row needs atoms that are not there
/// ([`StreamError::NoAtoms`]). A joint checks a whole frame's rows with it
/// before it accepts any of them.
pub fn usable_atoms<'a>(
    cfg: &StreamConfig,
    row: &Row,
    atoms: Option<&'a LearnedAtoms>,
) -> Result<Option<&'a LearnedAtoms>, StreamError> {
    if cfg.atoms.is_none() {
        // A stream without atoms (its blocks code no atom flag; a row
        // built by hand may still set one).
        let joints = usize::from(cfg.joints).min(MAX_JOINTS);
        let flagged = (0..joints).any(|j| row.members >> j & 1 == 1 && row.blocks[j].atoms);
        return if flagged {
            Err(StreamError::NoAtoms(None))
        } else {
            Ok(None)
        };
    }
    let atoms = atoms.filter(|a| Some(a.tag) == cfg.atoms && usize::from(a.r) == cfg.cont.order());
    let r = cfg.cont.order();
    for j in member_iter(row.members, cfg.joints) {
        let b = &row.blocks[j];
        if b.atoms && atoms.is_none_or(|a| usize::from(b.n) > r + 1 + usize::from(a.k)) {
            return Err(StreamError::NoAtoms(cfg.atoms));
        }
    }
    Ok(atoms)
}

/// Checks that `row` carries the joints `sched` says are due and that its
/// atom blocks are playable; the atoms to decode it with.
fn row_atoms<'a>(
    cfg: &StreamConfig,
    sched: &Schedule,
    row: &Row,
    atoms: Option<&'a LearnedAtoms>,
) -> Result<Option<&'a LearnedAtoms>, StreamError> {
    let expected = sched.members();
    if row.members != expected {
        return Err(StreamError::Members {
            expected,
            found: row.members,
        });
    }
    usable_atoms(cfg, row, atoms)
}

/// Stream time of `tick` \[s\] in a stream starting at `t0` (`cfg`: once
/// started).
fn tick_time(cfg: Option<&StreamConfig>, t0: f64, tick: u64) -> f64 {
    match cfg {
        Some(c) => t0 + tick as f64 * c.tick(),
        None => t0,
    }
}

/// Turns a start record and rows into each joint's segments, carrying end
/// states from segment to segment. Allocation-free.
#[derive(Debug, Clone)]
pub struct StreamDecoder {
    cfg: Option<StreamConfig>,
    state: [State; MAX_JOINTS],
    /// Each joint's last profile jerk (streams with profiles).
    jerk: [Option<f32>; MAX_JOINTS],
    sched: Schedule,
    t0: f64,
}

impl StreamDecoder {
    /// A decoder whose stream starts at time `t0` \[s\].
    pub fn new(t0: f64) -> Self {
        Self {
            cfg: None,
            state: [State::default(); MAX_JOINTS],
            jerk: [None; MAX_JOINTS],
            sched: Schedule::default(),
            t0,
        }
    }

    /// The configuration, once started.
    pub fn config(&self) -> Option<&StreamConfig> {
        self.cfg.as_ref()
    }

    /// Applies the start record.
    pub fn start(&mut self, s: &StartRecord) {
        self.cfg = Some(s.config);
        for (j, st) in self.state.iter_mut().enumerate() {
            *st = s.state(j);
        }
        self.jerk = [None; MAX_JOINTS];
        self.sched = Schedule::new(s.config.joints);
    }

    /// Which joint's segment ends when.
    pub fn schedule(&self) -> &Schedule {
        &self.sched
    }

    /// Time at which the next row starts \[s\].
    pub fn next_start(&self) -> f64 {
        self.time(self.sched.start())
    }

    /// Stream time of `tick` \[s\].
    pub fn time(&self, tick: u64) -> f64 {
        tick_time(self.cfg.as_ref(), self.t0, tick)
    }

    /// Each joint's current state (the end of its last segment).
    pub fn states(&self) -> &[State] {
        let n = self.cfg.map_or(0, |c| usize::from(c.joints));
        &self.state[..n]
    }

    /// Applies a row: writes each member joint's segment into `out[j]`
    /// (other entries are left alone) and advances those joints to their
    /// segments' end states. Returns the row's members. A row with atom
    /// blocks is refused ([`StreamError::NoAtoms`]): see [`Self::row_with`].
    pub fn row(&mut self, row: &Row, out: &mut [Segment]) -> Result<u8, StreamError> {
        self.row_with(row, None, out)
    }

    /// [`Self::row`] for a stream that may use learned atoms: `atoms` are the
    /// ones the joint received (caller-owned; they must carry the tag the
    /// start record names and the stream's continuity).
    pub fn row_with(
        &mut self,
        row: &Row,
        atoms: Option<&LearnedAtoms>,
        out: &mut [Segment],
    ) -> Result<u8, StreamError> {
        let cfg = self.cfg.ok_or(StreamError::NotStarted)?;
        let n = usize::from(cfg.joints);
        if out.len() < n {
            return Err(StreamError::JointCount {
                expected: out.len(),
                found: n,
            });
        }
        let atoms = row_atoms(&cfg, &self.sched, row, atoms)?;
        // Every member's profile and jerk checked before any joint moves
        // on: a refused row changes nothing.
        let mut jerk = self.jerk;
        for j in member_iter(row.members, cfg.joints) {
            let b = &row.blocks[j];
            if b.profile
                .is_some_and(|p| !cfg.profiles || !p.fits(row.ticks[j]))
            {
                return Err(StreamError::BadProfile);
            }
            jerk[j] = next_jerk(b, jerk[j])?;
        }
        for j in member_iter(row.members, cfg.joints) {
            let a = self.sched.end(j);
            let (t0, t1) = (self.time(a), self.time(a + u64::from(row.ticks[j])));
            if let Some(pb) = &row.blocks[j].profile {
                let seg = profile_segment(
                    &cfg,
                    pb,
                    self.jerk[j],
                    row.ticks[j],
                    (t0, t1 - t0),
                    self.state[j],
                )?;
                self.jerk[j] = jerk[j];
                self.state[j] = seg.end_state();
                out[j] = seg;
                continue;
            }
            let mut seg = block_segment(
                &cfg,
                &row.blocks[j],
                atoms,
                row.law.as_ref(),
                (t0, t1 - t0),
                self.state[j],
            );
            if row.blocks[j].pred && row.predictable(&cfg, j) {
                // The predictors are earlier members: decoded just now.
                predict(&mut seg, &cfg.pred, j, out);
            }
            self.state[j] = seg.end_state();
            out[j] = seg;
        }
        self.sched.advance(row);
        Ok(row.members)
    }
}

/// One joint's view of a stream: [`StreamDecoder`] for a single joint,
/// which is what a drive needs. It keeps this joint's state and the
/// schedule, and builds only this joint's segments (and, for a predicted
/// block, its predictors' coefficients, which do not depend on their
/// states): the segments are [`StreamDecoder`]'s for this joint, bit for
/// bit, at a fraction of the work when other joints are members too.
#[derive(Debug, Clone)]
pub struct JointDecoder {
    cfg: Option<StreamConfig>,
    joint: u8,
    state: State,
    /// This joint's last profile jerk.
    jerk: Option<f32>,
    sched: Schedule,
    t0: f64,
    /// `cfg.tick()`, once (two software f64 products fewer per row).
    tick_s: f64,
}

impl JointDecoder {
    /// A decoder for joint `joint` whose stream starts at time `t0` \[s\].
    pub fn new(joint: u8, t0: f64) -> Self {
        Self {
            cfg: None,
            joint,
            state: State::default(),
            jerk: None,
            sched: Schedule::default(),
            t0,
            tick_s: 0.0,
        }
    }

    /// Back to [`Self::new`]'s state for the same joint, in place.
    pub fn reset(&mut self, t0: f64) {
        self.cfg = None;
        self.state = State::default();
        self.jerk = None;
        self.sched = Schedule::default();
        self.t0 = t0;
        self.tick_s = 0.0;
    }

    /// The configuration, once started.
    pub fn config(&self) -> Option<&StreamConfig> {
        self.cfg.as_ref()
    }

    /// Applies the start record; an error if the stream has no such joint.
    pub fn start(&mut self, s: &StartRecord) -> Result<(), StreamError> {
        let j = usize::from(self.joint);
        if j >= usize::from(s.config.joints) {
            return Err(StreamError::JointCount {
                expected: j + 1,
                found: usize::from(s.config.joints),
            });
        }
        self.cfg = Some(s.config);
        self.tick_s = s.config.tick();
        self.state = s.state(j);
        self.jerk = None;
        self.sched = Schedule::new(s.config.joints);
        Ok(())
    }

    /// Which joint's segment ends when.
    pub fn schedule(&self) -> &Schedule {
        &self.sched
    }

    /// This joint's state: the end of its last segment.
    pub fn state(&self) -> State {
        self.state
    }

    /// Stream time of `tick` \[s\].
    pub fn time(&self, tick: u64) -> f64 {
        // `tick_time`'s expression, with the tick's length kept.
        match self.cfg {
            Some(_) => self.t0 + tick as f64 * self.tick_s,
            None => self.t0,
        }
    }

    /// Applies a row as [`StreamDecoder::row_with`] does: this joint's
    /// segment if it is a member, and the schedule advanced.
    pub fn row(
        &mut self,
        row: &Row,
        atoms: Option<&LearnedAtoms>,
    ) -> Result<Option<Segment>, StreamError> {
        let cfg = self.cfg.ok_or(StreamError::NotStarted)?;
        let atoms = row_atoms(&cfg, &self.sched, row, atoms)?;
        let j = usize::from(self.joint);
        let mut out = None;
        if row.members >> j & 1 == 1 {
            let span = |m: usize| {
                let a = self.sched.end(m);
                let t0 = self.time(a);
                (t0, self.time(a + u64::from(row.ticks[m])) - t0)
            };
            let (t0, dur) = span(j);
            if let Some(pb) = &row.blocks[j].profile {
                if !cfg.profiles {
                    return Err(StreamError::BadProfile);
                }
                let seg =
                    profile_segment(&cfg, pb, self.jerk, row.ticks[j], (t0, dur), self.state)?;
                self.jerk = next_jerk(&row.blocks[j], self.jerk)?;
                self.state = seg.end_state();
                self.sched.advance(row);
                return Ok(Some(seg));
            }
            let mut seg = Segment::hold(t0, dur, self.state, cfg.cont);
            let mut z = [0i64; MAX_COEFS];
            let predicted = row.blocks[j].pred && row.predictable(&cfg, j);
            match predicted
                .then(|| add_coefs(&cfg, row, j, true, false, &mut z, &mut 0))
                .flatten()
            {
                Some((n, warp, law)) => {
                    // A predicted block in integers: the f64 sum would be
                    // the same number (`add_coefs`), at a fraction of
                    // the software f64 on a drive's MCU.
                    let e = i32::from(cfg.exp) - i32::from(MAX_STEP_EXP);
                    for (c, &z) in seg.c[..n].iter_mut().zip(&z[..n]) {
                        *c = scaled(z, e);
                    }
                    (seg.n, seg.warp, seg.law) = (n, warp, law);
                }
                None => {
                    seg = block_segment(
                        &cfg,
                        &row.blocks[j],
                        atoms,
                        row.law.as_ref(),
                        (t0, dur),
                        self.state,
                    );
                    if predicted {
                        predict_with(&mut seg, &cfg.pred, j, |m| predictor(&cfg, row, atoms, m));
                    }
                }
            }
            self.state = seg.end_state();
            out = Some(seg);
        }
        self.sched.advance(row);
        Ok(out)
    }
}

/// The prediction's integers: a coefficient `z` steps of exponent `s` is
/// `z · 2^(s_max − s)` units of `2^(exp − s_max)` (`s_max` =
/// [`MAX_STEP_EXP`]), at most 2⁴⁷ in magnitude.
const _: () = assert!((MAX_COEF_MAGNITUDE as u64) << MAX_STEP_EXP <= 1 << 47);

/// Adds member `m`'s coefficients in `row` with its prediction, negated
/// if `neg`, to `z`, in units of `2^(exp − MAX_STEP_EXP)`; returns how many
/// it has and the warp and law its segment runs on: what [`block_segment`]
/// and [`predict_with`] compute for it (`top`: as [`JointDecoder::row`]
/// calls [`predictor`]; below it, only earlier joints predict). `None` if a
/// block involved has atoms or is out of a stream's range (a step exponent
/// above [`MAX_STEP_EXP`], a coefficient above [`MAX_COEF_MAGNITUDE`]), or
/// if 64 blocks or more are involved.
/// Otherwise every f64 addition of the float path is exact (each operand
/// and each partial sum is a multiple of the unit and a signed sum of the
/// blocks' terms, each at most 2⁴⁷ units: below 2⁵³ of them), so the
/// integers converted once give the same numbers bit for bit.
fn add_coefs(
    cfg: &StreamConfig,
    row: &Row,
    m: usize,
    top: bool,
    neg: bool,
    z: &mut [i64; MAX_COEFS],
    blocks: &mut u32,
) -> Option<(usize, f64, Option<Law>)> {
    let b = &row.blocks[m];
    *blocks += 1;
    let n = usize::from(b.n).min(MAX_COEFS);
    // A row read from a stream is always in range; one built by hand may
    // not be, and takes the float path.
    let in_range = b.s <= MAX_STEP_EXP
        && b.z[..n]
            .iter()
            .all(|c| c.unsigned_abs() <= MAX_COEF_MAGNITUDE as u64);
    if b.atoms || *blocks >= 64 || !in_range {
        return None;
    }
    let shift = u32::from(MAX_STEP_EXP - b.s);
    for (o, &c) in z.iter_mut().zip(&b.z[..n]) {
        let v = c << shift;
        *o = if neg { *o - v } else { *o + v };
    }
    let (mut warp, mut law) = (0.0, None);
    if b.n > 0 {
        if cfg.laws && row.law.is_some() {
            law = row.law;
        } else if cfg.warps {
            warp = f64::from(b.warp.clamp(-MAX_WARP, MAX_WARP)) / 8.0;
        }
    }
    let mut count = n;
    if b.pred && row.predictable(cfg, m) {
        let mut first = true;
        for k in member_iter(cfg.pred.of(m), MAX_JOINTS as u8) {
            let minus = cfg.pred.plus[m] >> k & 1 == 0;
            let (nk, wk, lk) = if top || k < m {
                add_coefs(cfg, row, k, false, neg ^ minus, z, blocks)?
            } else {
                (0, 0.0, None)
            };
            if first {
                (warp, law) = (wk, lk);
                first = false;
            }
            count = count.max(nk);
        }
    }
    Some((count, warp, law))
}

/// Member `m`'s segment in `row` as far as a prediction reads it (its
/// coefficients, warp and law, with its own prediction from earlier
/// members): predictors are earlier joints, so this ends.
fn predictor(cfg: &StreamConfig, row: &Row, atoms: Option<&LearnedAtoms>, m: usize) -> Segment {
    let mut seg = block_segment(
        cfg,
        &row.blocks[m],
        atoms,
        row.law.as_ref(),
        (0.0, 1.0),
        State::default(),
    );
    if row.blocks[m].pred && row.predictable(cfg, m) {
        // Only earlier joints (as a stream's own predictors are): a
        // configuration built by hand cannot make this recurse forever.
        predict_with(&mut seg, &cfg.pred, m, |k| {
            if k < m {
                predictor(cfg, row, atoms, k)
            } else {
                Segment::hold(0.0, 1.0, State::default(), cfg.cont)
            }
        });
    }
    seg
}
