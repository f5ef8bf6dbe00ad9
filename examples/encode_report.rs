//! Encodes a trajectory with the default MDLg encoder and reports bits and
//! the error measured on the decoded stream.
//!
//! `cargo run --release --example encode_report [-- <traj.csv> [tol_rad] [c0|c1|c2]]`

use mdlg_core::encoder::{encode, EncoderParams};
use mdlg_core::poly::Continuity;
use mdlg_core::read_csv_file;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| mdlg::asset("paper/PVT5.csv"));
    let tol: f64 = args
        .get(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(0.004f64.to_radians());
    let continuity = match args.get(2).map(String::as_str) {
        Some("c0") => Continuity::C0,
        Some("c2") => Continuity::C2,
        _ => Continuity::C1,
    };
    let traj = read_csv_file(&path)?;
    let t = std::time::Instant::now();
    let enc = encode(
        &traj,
        &EncoderParams {
            tol,
            continuity,
            ..Default::default()
        },
    )?;
    let secs = t.elapsed().as_secs_f64();
    let r = enc.reconstruct(traj.times());
    let mut worst = 0.0f64;
    for j in 0..traj.joints() {
        let e = traj
            .joint(j)
            .iter()
            .zip(&r[j])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        worst = worst.max(e);
    }
    println!(
        "{}: tol {tol:.3e} rad, {:?}{}: {} rows, start {} bits, total {} bits ({} bytes), max err {worst:.3e} rad, {:.1} ms ({:.2} M joint-samples/s)",
        path.display(),
        enc.start.config.cont,
        if enc.start.config.profiles { " with jerk profiles" } else { "" },
        enc.rows.len(),
        enc.start.bit_len(),
        enc.bits(),
        enc.bits().div_ceil(8),
        secs * 1e3,
        (traj.len() * traj.joints()) as f64 / secs / 1e6
    );
    let mut sched = mdlg_core::stream::Schedule::new(enc.start.config.joints);
    for row in &enc.rows {
        let members: Vec<usize> =
            mdlg_core::stream::member_iter(row.members, enc.start.config.joints).collect();
        let b: Vec<String> = members
            .iter()
            .map(|&j| {
                let bl = &row.blocks[j];
                format!(
                    "j{j}:{}t/{}/{}b/w{}{}",
                    row.ticks[j],
                    bl.profile
                        .map_or(format!("{}", bl.n), |p| format!("{}ph", p.n)),
                    row.block_len(&enc.start.config, j),
                    bl.warp,
                    if bl.pred { "/pred" } else { "" }
                )
            })
            .collect();
        println!(
            "  at {:5}  bits {:4}  span/n/bits {}{}",
            sched.start(),
            row.bit_len(&enc.start.config),
            b.join(" "),
            row.law.map_or(String::new(), |l| format!("  law {l:?}"))
        );
        if std::env::var_os("MDLG_DUMP").is_some() {
            for &j in &members {
                let bl = &row.blocks[j];
                println!(
                    "      j{j} s{} k{}/{} z {:?}",
                    bl.s,
                    bl.k,
                    bl.kb,
                    &bl.z[..bl.n as usize]
                );
            }
        }
        sched.advance(row);
    }
    Ok(())
}
