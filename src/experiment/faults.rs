//! Fault scenarios for `circle --faults <spec>`: a comma-separated list of
//! `loss=P`, `biterr=BER`, `spike=5ms@2%`, `drift=200ppm`, `busoff=j3@4s`,
//! `ferr=j2@6s`, `master-silent@6s` (joints 1 … 6; times in stream time).

use std::str::FromStr;

/// A parsed fault specification. Default: no fault.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSpec {
    /// Probability that a receiver drops a frame (every node).
    pub loss: f64,
    /// Bit error rate seen by every node's transceiver.
    pub biterr: f64,
    /// Receive-side latency spike: (extra delay \[s\], probability).
    pub spike: Option<(f64, f64)>,
    /// Joint clock drift magnitude \[ppm\]: odd joints fast, even joints slow.
    pub drift_ppm: f64,
    /// One joint's controller forced bus-off: (joint index 0 … 5, time \[s\]).
    pub busoff: Option<(usize, f64)>,
    /// One joint's drive loses track (following-error predicate): (joint, time \[s\]).
    pub ferr: Option<(usize, f64)>,
    /// The master stops sending at this time \[s\].
    pub master_silent: Option<f64>,
}

/// Why a fault specification does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultSpecError {
    /// A key that is not a fault.
    #[error(
        "unknown fault `{0}` (expected loss, biterr, spike, drift, busoff, ferr, master-silent)"
    )]
    Unknown(String),
    /// A value that does not parse or is out of range.
    #[error("fault `{key}`: bad value `{value}` ({expect})")]
    BadValue {
        /// Key.
        key: String,
        /// Value as given.
        value: String,
        /// What was expected.
        expect: &'static str,
    },
}

fn bad(key: &str, value: &str, expect: &'static str) -> FaultSpecError {
    FaultSpecError::BadValue {
        key: key.into(),
        value: value.into(),
        expect,
    }
}

fn seconds(key: &str, v: &str) -> Result<f64, FaultSpecError> {
    let (num, scale) = if let Some(x) = v.strip_suffix("ms") {
        (x, 1e-3)
    } else if let Some(x) = v.strip_suffix('s') {
        (x, 1.0)
    } else {
        return Err(bad(key, v, "a time like 6s or 5ms"));
    };
    let t: f64 = num
        .parse()
        .map_err(|_| bad(key, v, "a time like 6s or 5ms"))?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(bad(key, v, "a non-negative time"));
    }
    Ok(t * scale)
}

fn joint_at(key: &str, v: &str) -> Result<(usize, f64), FaultSpecError> {
    let (j, t) = v
        .split_once('@')
        .ok_or_else(|| bad(key, v, "jN@T, e.g. j3@4s"))?;
    let j: usize = j
        .strip_prefix('j')
        .and_then(|n| n.parse().ok())
        .filter(|n| (1..=6).contains(n))
        .ok_or_else(|| bad(key, v, "a joint j1 … j6"))?;
    Ok((j - 1, seconds(key, t)?))
}

fn probability(key: &str, v: &str) -> Result<f64, FaultSpecError> {
    let p: f64 = match v.strip_suffix('%') {
        Some(x) => x.parse::<f64>().map(|x| x / 100.0),
        None => v.parse(),
    }
    .map_err(|_| bad(key, v, "a probability 0 … 1 or a percentage"))?;
    if !(0.0..=1.0).contains(&p) {
        return Err(bad(key, v, "a probability 0 … 1 or a percentage"));
    }
    Ok(p)
}

impl FromStr for FaultSpec {
    type Err = FaultSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut f = FaultSpec::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            if let Some(t) = item.strip_prefix("master-silent@") {
                f.master_silent = Some(seconds("master-silent", t)?);
                continue;
            }
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| FaultSpecError::Unknown(item.into()))?;
            match key {
                "loss" => f.loss = probability(key, value)?,
                "biterr" => {
                    let b = probability(key, value)?;
                    if b > 1e-2 {
                        return Err(bad(key, value, "a bit error rate ≤ 1e-2"));
                    }
                    f.biterr = b;
                }
                "spike" => {
                    let (d, p) = value
                        .split_once('@')
                        .ok_or_else(|| bad(key, value, "DELAY@P, e.g. 5ms@2%"))?;
                    f.spike = Some((seconds(key, d)?, probability(key, p)?));
                }
                "drift" => {
                    let d: f64 = value
                        .strip_suffix("ppm")
                        .and_then(|x| x.parse().ok())
                        .filter(|d: &f64| d.is_finite() && d.abs() <= 1000.0)
                        .ok_or_else(|| bad(key, value, "a drift like 200ppm (≤ 1000)"))?;
                    f.drift_ppm = d.abs();
                }
                "busoff" => f.busoff = Some(joint_at(key, value)?),
                "ferr" => f.ferr = Some(joint_at(key, value)?),
                _ => return Err(FaultSpecError::Unknown(key.into())),
            }
        }
        Ok(f)
    }
}

impl FaultSpec {
    /// Whether nothing is injected.
    pub fn is_none(&self) -> bool {
        *self == FaultSpec::default()
    }

    /// Drift of joint `j` \[ppm\]: + for joints 1, 3, 5; − for 2, 4, 6.
    pub fn drift_of(&self, j: usize) -> f64 {
        if j % 2 == 0 {
            self.drift_ppm
        } else {
            -self.drift_ppm
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_rejects_the_rest() {
        let f: FaultSpec = "loss=0.1,drift=200ppm,spike=5ms@2%,busoff=j3@4s,ferr=j2@6s,master-silent@6s,biterr=1e-4"
            .parse()
            .unwrap();
        assert_eq!(f.loss, 0.1);
        assert_eq!(f.drift_ppm, 200.0);
        assert_eq!(f.spike, Some((5e-3, 0.02)));
        assert_eq!(f.busoff, Some((2, 4.0)));
        assert_eq!(f.ferr, Some((1, 6.0)));
        assert_eq!(f.master_silent, Some(6.0));
        assert_eq!(f.biterr, 1e-4);
        assert!("".parse::<FaultSpec>().unwrap().is_none());
        for bad in [
            "loss=2",
            "loss=x",
            "nope=1",
            "busoff=j9@1s",
            "busoff=j1",
            "spike=5ms",
            "drift=5",
            "ferr=j1@-1s",
            "master-silent@x",
        ] {
            assert!(bad.parse::<FaultSpec>().is_err(), "{bad}");
        }
    }
}
