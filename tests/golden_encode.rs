//! `mdlg encode --json` (timings aside) and a hash of the frames it writes,
//! for PVT5 and generated ptp/path/demo moves at 1e-4 and 1e-5 rad across
//! `--spans`, `--effort` and `--continuity`, are the same as committed in
//! `assets/golden/encode.json`: a refactor of the encoder or the wire format
//! changes no output bit. A change that means to move them regenerates the
//! file with `MDLG_BLESS=1 cargo test --test golden_encode` and says why.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn mdlg(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mdlg"))
        .args(args)
        .output()
        .unwrap()
}

/// FNV-1a, 64 bits: enough to tell two frame logs apart.
fn fnv64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// One case: its name, the input and the encoder flags.
fn cases(dir: &Path) -> Vec<(String, PathBuf, Vec<&'static str>)> {
    let mut inputs = vec![(
        "pvt5".to_string(),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/paper/PVT5.csv"),
    )];
    for kind in ["ptp", "path", "demo"] {
        let p = dir.join(format!("{kind}.csv"));
        let out = mdlg(&[
            "gen",
            kind,
            "--seed",
            "1",
            "--duration",
            "1",
            "-o",
            p.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        inputs.push((format!("{kind}-seed1-1s"), p));
    }
    let flags: [&[&str]; 6] = [
        &[],
        &["--spans", "shared"],
        &["--spans", "per-joint"],
        &["--effort", "fast"],
        &["--continuity", "c0"],
        &["--continuity", "c2"],
    ];
    let mut out = Vec::new();
    for (name, path) in &inputs {
        for tol in ["1e-4", "1e-5"] {
            for f in flags {
                let mut args = vec!["--tol", tol];
                args.extend_from_slice(f);
                out.push((format!("{name} {}", args.join(" ")), path.clone(), args));
            }
        }
    }
    out
}

/// The JSON summary without its timing, and the log's hash.
fn run(dir: &Path, i: usize, path: &Path, args: &[&str]) -> Value {
    let log = dir.join(format!("case{i}.log"));
    let mut a = vec!["encode", path.to_str().unwrap()];
    a.extend_from_slice(args);
    a.extend_from_slice(&["-o", log.to_str().unwrap(), "--json"]);
    let out = mdlg(&a);
    assert!(
        out.status.success(),
        "{a:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut v: Value = serde_json::from_slice(&out.stdout).unwrap();
    v.as_object_mut().unwrap().remove("encode_seconds");
    let bytes = std::fs::read(&log).unwrap();
    v["log_fnv64"] = Value::String(format!("{:016x}", fnv64(&bytes)));
    v
}

#[test]
fn encode_outputs_match_the_golden() {
    let dir = std::env::temp_dir().join(format!("mdlg-golden-encode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = cases(&dir);
    // Two at a time: the encodes are independent and CI has two cores.
    let results: Vec<(String, Value)> = std::thread::scope(|s| {
        let half = cases.len().div_ceil(2);
        let handles: Vec<_> = cases
            .chunks(half)
            .enumerate()
            .map(|(c, chunk)| {
                let dir = &dir;
                s.spawn(move || {
                    chunk
                        .iter()
                        .enumerate()
                        .map(|(i, (name, path, args))| {
                            (name.clone(), run(dir, c * half + i, path, args))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let got: BTreeMap<String, Value> = results.into_iter().collect();
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/golden/encode.json");
    let text = serde_json::to_string_pretty(&got).unwrap() + "\n";
    let _ = std::fs::remove_dir_all(&dir);
    if std::env::var("MDLG_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&golden, &text).unwrap();
        return;
    }
    // Compared as text: the same run prints the same numbers, and a
    // float parsed back from the file need not be bit-identical.
    let want_text = std::fs::read_to_string(&golden).unwrap();
    if text == want_text {
        return;
    }
    let want: BTreeMap<String, Value> = serde_json::from_str(&want_text).unwrap();
    let differ: Vec<&String> = got
        .keys()
        .filter(|k| {
            let w = want.get(*k).map(|v| serde_json::to_string(v).unwrap());
            w != Some(serde_json::to_string(&got[*k]).unwrap())
        })
        .collect();
    match differ.first() {
        Some(k) => panic!(
            "{} of {} cases differ from assets/golden/encode.json, first {k}: got {}, want {}",
            differ.len(),
            got.len(),
            got[*k],
            want.get(*k).unwrap_or(&Value::Null)
        ),
        None => panic!(
            "cases changed ({} now, {} in the golden): regenerate with MDLG_BLESS=1",
            got.len(),
            want.len()
        ),
    }
}
