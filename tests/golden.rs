//! `circle --json` is the same, field for field, as the report committed in
//! `assets/golden/` (every method on the paper's circle, and MDLg under each
//! fault of the README's table). A change that moves a figure must say so
//! and regenerate them:
//! `cargo run --release --bin circle -- --json --no-files > assets/golden/circle.json`
//! and, for each spec, `--method mdlg --faults <spec>` into `faults-<spec>.json`
//! (`=` `@` `%` `,` written `_` `a` `_` `+`).

use std::path::PathBuf;
use std::process::Command;

fn circle(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_circle"))
        .args(["--json", "--no-files", "--out"])
        .arg(std::env::temp_dir().join("mdlg-golden"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn golden(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets/golden")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn circle_report_matches_the_golden() {
    assert_eq!(circle(&[]), golden("circle.json"));
}

#[test]
fn fault_reports_match_the_goldens() {
    for spec in [
        "loss=0.01",
        "loss=0.1",
        "biterr=1e-4",
        "spike=5ms@2%",
        "drift=200ppm",
        "busoff=j3@4s",
        "ferr=j2@6s",
        "master-silent@6s",
        "loss=0.1,drift=200ppm",
    ] {
        let file: String = spec
            .chars()
            .map(|c| match c {
                '=' | '%' => '_',
                '@' => 'a',
                ',' => '+',
                c => c,
            })
            .collect();
        let got = circle(&["--method", "mdlg", "--faults", spec]);
        assert_eq!(got, golden(&format!("faults-{file}.json")), "{spec}");
    }
}
