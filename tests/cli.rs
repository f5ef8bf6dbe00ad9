//! The `mdlg` binary end to end: gen → encode → decode (and inspect), for
//! MDLg and a baseline; the rebuilt trajectory meets tol at every sample.

use std::path::Path;
use std::process::Command;

fn mdlg(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mdlg"))
        .args(args)
        .output()
        .unwrap()
}

fn max_diff(a: &Path, b: &Path) -> f64 {
    let ta = mdlg_core::read_csv_file(a).unwrap();
    let tb = mdlg_core::read_csv_file(b).unwrap();
    assert_eq!(ta.len(), tb.len());
    assert_eq!(ta.joints(), tb.joints());
    (0..ta.joints())
        .flat_map(|j| {
            ta.joint(j)
                .iter()
                .zip(tb.joint(j))
                .map(|(x, y)| (x - y).abs())
                .collect::<Vec<_>>()
        })
        .fold(0.0, f64::max)
}

#[test]
fn gen_encode_decode_round_trip_within_tol() {
    let dir = std::env::temp_dir().join(format!("mdlg-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let traj = dir.join("ptp.csv");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let out = mdlg(&[
        "gen",
        "ptp",
        "--seed",
        "3",
        "--duration",
        "2",
        "-o",
        &s(&traj),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tol = 1e-4;
    for (transport, effort) in [
        ("mdlg", "best"),
        ("mdlg", "fast"),
        ("pvt", "best"),
        ("stream", "best"),
    ] {
        // `method` names the run in messages and file names.
        let method = &*format!("{transport}-{effort}");
        let log = dir.join(format!("{method}.log"));
        let out = mdlg(&[
            "encode",
            &s(&traj),
            "--tol",
            "1e-4",
            "--method",
            transport,
            "--effort",
            effort,
            "-o",
            &s(&log),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(j["joints"], 6);
        assert!(
            j["max_abs_err_rad"].as_f64().unwrap() <= tol,
            "{method}: {j}"
        );
        assert!(j["realtime"]["wire_bits_exact"].as_u64().unwrap() > 0);
        // The log holds exactly the frames counted.
        let lines = std::fs::read_to_string(&log).unwrap().lines().count() as u64;
        assert_eq!(lines, j["realtime"]["frames"].as_u64().unwrap(), "{method}");
        let rec = dir.join(format!("{method}-rec.csv"));
        let out = mdlg(&["decode", &s(&log), "--at", &s(&traj), "-o", &s(&rec)]);
        assert!(
            out.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let e = max_diff(&traj, &rec);
        assert!(e <= tol, "{method}: decoded error {e}");
        let out = mdlg(&["inspect", &s(&log), "--json"]);
        assert!(out.status.success());
        let k: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(k["total"]["frames"].as_u64().unwrap(), lines);
    }
    // Bad input: a clear error, non-zero exit.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t,q1\n0,0\n0.001,NaN\n").unwrap();
    let out = mdlg(&[
        "encode",
        &s(&bad),
        "--tol",
        "1e-4",
        "-o",
        &s(&dir.join("x.log")),
    ]);
    assert!(!out.status.success());
    assert!(!String::from_utf8_lossy(&out.stderr).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `learn` writes an alphabet that `encode --atoms` accepts; the log it
/// writes decodes within tol whether the atoms were kept or dropped, and a
/// file that is not an alphabet is a clear error.
#[test]
fn learn_then_encode_with_atoms_round_trips() {
    let dir = std::env::temp_dir().join(format!("mdlg-cli-atoms-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let traj = dir.join("demo.csv");
    let ok = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        o
    };
    ok(mdlg(&[
        "gen",
        "demo",
        "--seed",
        "4",
        "--duration",
        "2",
        "-o",
        &s(&traj),
    ]));
    let atoms = dir.join("atoms.bin");
    ok(mdlg(&[
        "learn",
        &s(&traj),
        "--tol",
        "1e-5",
        "--atoms",
        "3",
        "-o",
        &s(&atoms),
    ]));
    assert_eq!(std::fs::read(&atoms).unwrap().len(), 4 + 3 * 4 * 12);
    let log = dir.join("a.log");
    let out = ok(mdlg(&[
        "encode",
        &s(&traj),
        "--tol",
        "1e-5",
        "--atoms",
        &s(&atoms),
        "-o",
        &s(&log),
        "--json",
    ]));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["atoms"]["offered"], true);
    let used = j["atoms"]["used"].as_bool().unwrap();
    assert_eq!(used, j["setup"]["frames"].as_u64().unwrap() > 0);
    assert!(j["max_abs_err_rad"].as_f64().unwrap() <= 1e-5);
    let recon = dir.join("r.csv");
    ok(mdlg(&[
        "decode",
        &s(&log),
        "-o",
        &s(&recon),
        "--at",
        &s(&traj),
    ]));
    assert!(max_diff(&traj, &recon) <= 1e-5);
    let out = mdlg(&[
        "encode",
        &s(&traj),
        "--tol",
        "1e-5",
        "--atoms",
        &s(&traj),
        "-o",
        &s(&log),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a learned-atoms file"));
}

/// `mdlg play` streams a generated move through the master library to six
/// emulated joints: the move plays out, every joint acknowledges every
/// segment frame with no fault; a missing file is a clear error.
#[test]
fn play_streams_a_move_through_the_master_to_emulated_joints() {
    let dir = std::env::temp_dir().join(format!("mdlg-play-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let traj = dir.join("ptp.csv");
    let p = traj.to_str().unwrap();
    let out = mdlg(&["gen", "ptp", "--seed", "2", "--duration", "3", "-o", p]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = mdlg(&["play", p, "--tol", "1e-4"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("AllPlayed"), "{text}");
    let frames: u32 = text
        .lines()
        .next()
        .and_then(|l| l.split(", ").last())
        .and_then(|w| w.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no frame count in {text}"));
    let joints: Vec<&str> = text.lines().filter(|l| l.starts_with("joint ")).collect();
    assert_eq!(joints.len(), 6, "{text}");
    for l in joints {
        assert!(l.contains("fault None"), "{l}");
        assert!(l.contains(&format!("acknowledged frame {frames},")), "{l}");
    }
    // The secured mode: a key file and the master's session counter, which
    // each run raises before it opens its session.
    let key = dir.join("arm.key");
    std::fs::write(&key, "00112233445566778899aabbccddeeff\n").unwrap();
    let sess = dir.join("session");
    std::fs::write(&sess, "41\n").unwrap();
    let (k, s) = (key.to_str().unwrap(), sess.to_str().unwrap());
    let out = mdlg(&[
        "play",
        p,
        "--tol",
        "1e-4",
        "--key-file",
        k,
        "--session-file",
        s,
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("secured mode: session 42"), "{text}");
    assert!(text.contains("AllPlayed"), "{text}");
    assert!(text.contains("(0 failed authentication)"), "{text}");
    assert_eq!(std::fs::read_to_string(&sess).unwrap().trim(), "42");
    std::fs::write(&key, "not a key").unwrap();
    let out = mdlg(&["play", p, "--key-file", k, "--session-file", s]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("32 hexadecimal digits"));
    let out = mdlg(&["play", "/nonexistent.csv"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonexistent.csv"));
    let _ = std::fs::remove_dir_all(&dir);
}
