//! The planner classes issue 17 names as weak (`assets/weak/`, written by
//! `tools/weak_classes.py` with Ruckig (S-curves between rests, fly-by
//! waypoints), TOPP-RA and sums of sinusoids):
//! every file encodes, its frames decode (`mdlg encode` reads them back)
//! and the decoded trajectory is within tol. One of them (a Ruckig
//! S-curve at 1e-4) once gave a time law whose knot did not fit its field,
//! and its stream did not decode.

use std::process::Command;

#[test]
fn real_planner_trajectories_encode_and_decode_within_tol() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/weak");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 11);
    let out = std::env::temp_dir().join(format!("mdlg-weak-{}.log", std::process::id()));
    for f in &files {
        for tol in ["1e-4", "1e-5"] {
            let o = Command::new(env!("CARGO_BIN_EXE_mdlg"))
                .args([
                    "encode",
                    f.to_str().unwrap(),
                    "--tol",
                    tol,
                    "--json",
                    "--output",
                ])
                .arg(&out)
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "{} at {tol}: {}",
                f.display(),
                String::from_utf8_lossy(&o.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            let err = v["max_abs_err_rad"].as_f64().unwrap();
            assert!(err <= tol.parse::<f64>().unwrap(), "{}: {err}", f.display());
        }
    }
    let _ = std::fs::remove_file(out);
}
