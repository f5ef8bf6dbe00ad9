//! End to end: a shortened circle through every method, bus, joints and
//! arm; the report's invariants; the outputs read back.

use arm_sim::{Chain, Circle};
use mdlg::experiment::{self, output, Method, Setup};

#[test]
fn shortened_circle_report_invariants_and_outputs() {
    let circle = Circle {
        radius: 0.3,
        duration: 6.0,
        ..Circle::default()
    };
    let tol = 1e-6;
    let setup = Setup {
        record: true,
        ..Setup::circle("40-255", Chain::irb4600_40_255(), circle, tol, 1).unwrap()
    };
    let runs: Vec<_> = Method::ALL
        .iter()
        .map(|&m| experiment::run(&setup, m).unwrap())
        .collect();
    let r = |name: &str| &runs.iter().find(|r| r.report.name == name).unwrap().report;
    for run in &runs {
        let m = &run.report;
        assert_eq!(m.stops, 0, "{}", m.name);
        assert_eq!(m.segments_lost, 0, "{}", m.name);
        assert_eq!(m.deadline_misses, 0, "{}", m.name);
        assert_eq!(m.underrun_ticks, 0, "{}", m.name);
        assert!(
            m.tcp_err_max_mm.is_finite() && m.tcp_err_max_mm < 0.1,
            "{m:?}"
        );
        assert!(run.series.t.len() >= 6000);
    }
    // The guarantee holds on the references the joints played.
    // The encoder bounds the error at the sample instants; a joint plays
    // at its synchronised clock's idea of the instant, so the clock error
    // times the fastest joint velocity adds to the bound.
    let vmax = (0..setup.traj.joints())
        .flat_map(|j| {
            let q = setup.traj.joint(j);
            let t = setup.traj.times();
            (1..q.len()).map(move |k| ((q[k] - q[k - 1]) / (t[k] - t[k - 1])).abs())
        })
        .fold(0.0, f64::max);
    for name in ["mdlg", "pvt"] {
        let m = r(name);
        let bound = tol + vmax * m.clock_err_max_us * 1e-6;
        assert!(m.ref_err_max_rad <= bound * (1.0 + 1e-9), "{bound} {m:?}");
    }
    assert!(r("csp-1khz").ref_err_max_rad <= 1e-8);
    // Same tool path as 1 kHz streaming within 1 % or 1 µm.
    let (a, b) = (r("mdlg").tcp_err_max_mm, r("csp-1khz").tcp_err_max_mm);
    assert!(a <= b * 1.01 + 1e-3, "mdlg {a} mm vs csp {b} mm");
    // Wire bits: MDLg at most 1/100 of CSP; streaming slower is cheaper.
    assert!(100 * r("mdlg").wire_bits <= r("csp-1khz").wire_bits);
    assert!(r("stream-25ms").wire_bits < r("csp-1khz").wire_bits);
    assert!(r("mdlg").max_ref_step_rad <= tol);
    // Outputs: report JSON, MCAP (read back), candump, plots.
    let dir = std::env::temp_dir().join(format!("mdlg-circle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let report = output::Report::new(&setup, &runs, "");
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["methods"].as_array().unwrap().len(), 5);
    for key in [
        "numbers",
        "payload_bytes",
        "frames",
        "wire_bits",
        "bus_load_pct",
        "setup_bytes",
        "ref_err_max_rad",
        "ref_err_rms_rad",
        "tcp_err_max_mm",
        "tcp_err_rms_mm",
        "deadline_misses",
        "stops",
        "segments_lost",
        "max_ref_step_rad",
    ] {
        assert!(json["methods"][0].get(key).is_some(), "{key}");
    }
    let mcap_path = dir.join("circle.mcap");
    output::write_mcap(&mcap_path, &setup, &runs).unwrap();
    let bytes = std::fs::read(&mcap_path).unwrap();
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *topics.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    for t in [
        "/tf",
        "/arm",
        "/ideal",
        "/mdlg/joints",
        "/mdlg/path",
        "/mdlg/bus/frames",
        "/csp-1khz/bus/load",
    ] {
        assert!(
            topics.get(t).copied().unwrap_or(0) > 0,
            "topic {t} in {topics:?}"
        );
    }
    output::write_candump(&dir.join("frames.log"), &runs[0]).unwrap();
    let log = std::fs::read_to_string(dir.join("frames.log")).unwrap();
    assert!(log
        .lines()
        .all(|l| mdlg_wire::candump::parse_line(l).is_ok()));
    output::write_plots(&dir, &setup, &runs).unwrap();
    for f in ["path_top.png", "path_error.svg", "bus_load.png"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_options_are_clear_errors() {
    let exe = env!("CARGO_BIN_EXE_circle");
    for args in [
        &["--method", "nope"][..],
        &["--bus", "9/9"],
        &["--variant", "x"],
        &["--tol", "-1"],
    ] {
        let out = std::process::Command::new(exe)
            .args(args)
            .args(["--no-files", "--out"])
            .arg(std::env::temp_dir().join("mdlg-circle-bad"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(args[0]) || err.contains("error"),
            "{args:?}: {err}"
        );
    }
}
