//! What a run leaves behind: `report.json`, `circle.mcap` (Foxglove
//! schemas where one fits), PNG and SVG plots, and `frames.log` (candump).

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;

use anyhow::Context;
use foxglove::messages as fg;
use foxglove::Encode;
use serde::Serialize;

use super::{Ideal, MethodReport, MethodRun, Series, Setup};
use bus_sim::Phy;

/// Bus settings in the report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BusReport {
    /// Nominal bit rate [bit/s].
    pub nominal_bps: u32,
    /// Data bit rate [bit/s] (= nominal for classical CAN).
    pub data_bps: u32,
}

/// The whole report (`report.json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    /// Arm variant.
    pub variant: String,
    /// Bus.
    pub bus: BusReport,
    /// Trajectory duration \[s\].
    pub duration_s: f64,
    /// Encoder tolerance \[rad\].
    pub tol_rad: f64,
    /// Fault specification (empty: none).
    pub faults: String,
    /// One row per method.
    pub methods: Vec<MethodReport>,
}

impl Report {
    /// The report of `runs`.
    pub fn new(setup: &Setup, runs: &[MethodRun], faults: &str) -> Self {
        let (nominal_bps, data_bps) = match setup.phy {
            Phy::Fd {
                nominal_bps,
                data_bps,
            } => (nominal_bps, data_bps),
            Phy::Classic { bps } => (bps, bps),
        };
        Self {
            variant: setup.variant.clone(),
            bus: BusReport {
                nominal_bps,
                data_bps,
            },
            duration_s: setup.traj.duration(),
            tol_rad: setup.tol,
            faults: faults.into(),
            methods: runs.iter().map(|r| r.report.clone()).collect(),
        }
    }

    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "| method | numbers | payload B | frames | wire bits | bus load % | setup B | ref err max [rad] | ref err rms [rad] | tcp err max [mm] | tcp err rms [mm] | deadline misses | stops | lost |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for m in &self.methods {
            s += &format!(
                "| {} | {} | {} | {} | {} | {:.2} | {} | {:.2e} | {:.2e} | {:.4} | {:.4} | {} | {} | {} |\n",
                m.name,
                m.numbers,
                m.payload_bytes,
                m.frames,
                m.wire_bits,
                m.bus_load_pct,
                m.setup_bytes,
                m.ref_err_max_rad,
                m.ref_err_rms_rad,
                m.tcp_err_max_mm,
                m.tcp_err_rms_mm,
                m.deadline_misses,
                m.stops,
                m.segments_lost
            );
        }
        s
    }
}

fn ts(ns: u64) -> fg::Timestamp {
    fg::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn put<T: Encode, W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    channel: u16,
    seq: u32,
    t_ns: u64,
    msg: &T,
) -> anyhow::Result<()> {
    let mut buf = Vec::new();
    msg.encode(&mut buf)
        .map_err(|e| anyhow::anyhow!("encode: {e}"))?;
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: t_ns,
            publish_time: t_ns,
        },
        &buf,
    )?;
    Ok(())
}

fn channel<T: Encode, W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    topic: &str,
) -> anyhow::Result<u16> {
    let schema = T::get_schema().context("schema")?;
    let sid = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
    Ok(w.add_channel(sid, topic, &T::get_message_encoding(), &BTreeMap::new())?)
}

fn vec3(v: &nalgebra::Vector3<f64>) -> fg::Vector3 {
    fg::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> fg::Quaternion {
    fg::Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

const LINKS: [&str; 7] = [
    "base_link",
    "link_1",
    "link_2",
    "link_3",
    "link_4",
    "link_5",
    "link_6",
];

const JOINT_SCHEMA: &str = r#"{"type":"object","title":"mdlg.JointStates","properties":{
"t":{"type":"number","description":"stream time [s]"},
"q_ref":{"type":"array","items":{"type":"number"},"description":"reference [rad]"},
"q":{"type":"array","items":{"type":"number"},"description":"arm joint positions [rad]"},
"path_err_mm":{"type":"number"}}}"#;

/// Writes `circle.mcap`: per method `/{name}/joints` (JSON, 100 Hz),
/// `/{name}/path` (SceneUpdate line of the tool path), `/{name}/bus/frames`
/// and `/{name}/bus/load`; for the first run `/tf` (FrameTransforms of the
/// links, 100 Hz) and `/arm` (SceneUpdate boxes on the links); `/ideal`
/// (the ideal circle).
pub fn write_mcap(path: &Path, setup: &Setup, runs: &[MethodRun]) -> anyhow::Result<()> {
    let file = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    let mut w = mcap::Writer::new(file)?;
    let off = 1_000_000_000u64; // log times start at 1 s: stream time + 1 s
    let t_of = |t: f64| off + (t.max(0.0) * 1e9) as u64;
    let scene = channel::<fg::SceneUpdate, _>(&mut w, "/ideal")?;
    if let Ideal::Circle(c) = &setup.ideal {
        let pts = (0..=360)
            .map(|i| {
                let a = (i as f64).to_radians();
                fg::Point3 {
                    x: c.centre.x + c.radius * a.cos(),
                    y: c.centre.y + c.radius * a.sin(),
                    z: c.centre.z,
                }
            })
            .collect();
        put(
            &mut w,
            scene,
            0,
            off,
            &line_entity("ideal", pts, [0.2, 0.8, 0.2]),
        )?;
    }
    for (m, run) in runs.iter().enumerate() {
        let name = &run.report.name;
        let meta = BTreeMap::new();
        let js = w.add_schema("mdlg.JointStates", "jsonschema", JOINT_SCHEMA.as_bytes())?;
        let jc = w.add_channel(js, &format!("/{name}/joints"), "json", &meta)?;
        let s = &run.series;
        for (i, k) in (0..s.t.len()).step_by(10).enumerate() {
            let msg = serde_json::json!({
                "t": s.t[k], "q_ref": s.q_ref[k], "q": s.q[k], "path_err_mm": s.path_err[k] * 1e3,
            });
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: jc,
                    sequence: i as u32,
                    log_time: t_of(s.t[k]),
                    publish_time: t_of(s.t[k]),
                },
                msg.to_string().as_bytes(),
            )?;
        }
        let pc = channel::<fg::SceneUpdate, _>(&mut w, &format!("/{name}/path"))?;
        let pts: Vec<fg::Point3> = s
            .tool
            .iter()
            .step_by(10)
            .map(|p| fg::Point3 {
                x: p[0],
                y: p[1],
                z: p[2],
            })
            .collect();
        let colour = [
            [0.9, 0.2, 0.1],
            [0.2, 0.3, 0.9],
            [0.6, 0.2, 0.8],
            [0.9, 0.6, 0.1],
            [0.3, 0.7, 0.7],
        ][m % 5];
        let end = s.t.last().copied().unwrap_or(0.0);
        put(&mut w, pc, 0, t_of(end), &line_entity(name, pts, colour))?;
        if m == 0 {
            write_links(&mut w, setup, s, t_of)?;
        }
        if setup.record {
            let shift = off.saturating_sub(run.start_ns);
            bus_sim::record::write_mcap(&run.bus, 10, &format!("/{name}"), shift, &mut w)?;
        }
    }
    w.finish()?;
    Ok(())
}

/// `/tf` (the links' FrameTransforms, 100 Hz) and `/arm` (SceneUpdate
/// boxes on the links) from one run's series.
fn write_links<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    setup: &Setup,
    s: &Series,
    t_of: impl Fn(f64) -> u64,
) -> anyhow::Result<()> {
    let off = t_of(0.0);
    let tf = channel::<fg::FrameTransforms, _>(w, "/tf")?;
    for (i, (t, poses)) in s.links.iter().enumerate() {
        let transforms = (0..7)
            .map(|k| {
                let rel = if k == 0 {
                    poses[0]
                } else {
                    poses[k - 1].inverse() * poses[k]
                };
                fg::FrameTransform {
                    timestamp: Some(ts(t_of(*t))),
                    parent_frame_id: if k == 0 {
                        "world".into()
                    } else {
                        LINKS[k - 1].into()
                    },
                    child_frame_id: LINKS[k].into(),
                    translation: Some(vec3(&rel.translation.vector)),
                    rotation: Some(quat(&rel.rotation)),
                }
            })
            .collect();
        put(
            w,
            tf,
            i as u32,
            t_of(*t),
            &fg::FrameTransforms { transforms },
        )?;
    }
    let arm = channel::<fg::SceneUpdate, _>(w, "/arm")?;
    let entities = setup
        .chain
        .links
        .iter()
        .enumerate()
        .map(|(k, l)| fg::SceneEntity {
            timestamp: Some(ts(off)),
            frame_id: LINKS[k].into(),
            id: LINKS[k].into(),
            frame_locked: true,
            cubes: vec![fg::CubePrimitive {
                pose: Some(fg::Pose {
                    position: Some(vec3(&l.com)),
                    orientation: Some(fg::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }),
                size: Some(box_size(l)),
                color: Some(fg::Color {
                    r: 0.95,
                    g: 0.6,
                    b: 0.1,
                    a: 0.8,
                }),
            }],
            ..Default::default()
        })
        .collect();
    put(
        w,
        arm,
        0,
        off,
        &fg::SceneUpdate {
            deletions: vec![],
            entities,
        },
    )?;
    Ok(())
}

/// A box of the link's inertia (the URDF's box): recover its edges from
/// the principal moments of a solid box.
fn box_size(l: &arm_sim::model::Link) -> fg::Vector3 {
    let (ix, iy, iz) = (l.inertia[(0, 0)], l.inertia[(1, 1)], l.inertia[(2, 2)]);
    let k = 6.0 / l.mass;
    let e = |a: f64, b: f64, c: f64| (k * (a + b - c)).max(1e-6).sqrt();
    fg::Vector3 {
        x: e(iy, iz, ix),
        y: e(ix, iz, iy),
        z: e(ix, iy, iz),
    }
}

fn line_entity(id: &str, points: Vec<fg::Point3>, rgb: [f64; 3]) -> fg::SceneUpdate {
    fg::SceneUpdate {
        deletions: vec![],
        entities: vec![fg::SceneEntity {
            frame_id: "world".into(),
            id: id.into(),
            lines: vec![fg::LinePrimitive {
                r#type: 0,
                pose: Some(fg::Pose {
                    position: Some(fg::Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                    }),
                    orientation: Some(fg::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }),
                thickness: 2.0,
                scale_invariant: true,
                points,
                color: Some(fg::Color {
                    r: rgb[0],
                    g: rgb[1],
                    b: rgb[2],
                    a: 1.0,
                }),
                ..Default::default()
            }],
            ..Default::default()
        }],
    }
}

/// Writes `frames.log`: every frame of `run`'s bus in candump format.
pub fn write_candump(path: &Path, run: &MethodRun) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    bus_sim::record::write_candump(&run.bus, "can0", &mut f)?;
    f.flush()?;
    Ok(())
}

mod plots {
    //! The drawing of `write_plots`'s charts.

    use super::*;
    use plotters::prelude::*;

    /// The tool path from above against the ideal circle.
    pub(super) fn path_top<DB: plotters::prelude::DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        setup: &Setup,
        runs: &[MethodRun],
        colours: &[RGBColor],
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for r in runs {
            for p in &r.series.tool {
                x0 = x0.min(p[0]);
                x1 = x1.max(p[0]);
                y0 = y0.min(p[1]);
                y1 = y1.max(p[1]);
            }
        }
        let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-3);
        let mut chart = ChartBuilder::on(&root)
            .caption("Tool path seen from above [m]", ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .draw()?;
        if let Ideal::Circle(c) = &setup.ideal {
            chart
                .draw_series(LineSeries::new(
                    (0..=360).map(|i| {
                        let a = (i as f64).to_radians();
                        (
                            c.centre.x + c.radius * a.cos(),
                            c.centre.y + c.radius * a.sin(),
                        )
                    }),
                    BLACK.stroke_width(3),
                ))?
                .label("ideal")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
        for (i, r) in runs.iter().enumerate() {
            let c = colours[i % colours.len()];
            chart
                .draw_series(LineSeries::new(
                    r.series.tool.iter().step_by(5).map(|p| (p[0], p[1])),
                    c.stroke_width(1),
                ))?
                .label(r.report.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()
    }
    /// One line per method over time.
    pub(super) fn over_time<DB: plotters::prelude::DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        title: &str,
        ylabel: &str,
        series: &[(String, Vec<(f64, f64)>)],
        colours: &[RGBColor],
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let t1 = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.0))
            .fold(1e-3, f64::max);
        let y1 = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold(1e-9, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, 0.0..y1)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(ylabel)
            .draw()?;
        for (i, (name, pts)) in series.iter().enumerate() {
            let c = colours[i % colours.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(1)))?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()
    }
}

/// The plots' text face, shipped with the project (DejaVu Sans, its
/// licence beside it in `assets/fonts/`): no system font library, and the
/// same text on every machine.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers [`FONT`] as plotters' `sans-serif` (once per process).
fn register_font() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
            .is_ok()
    });
    anyhow::ensure!(ok, "the shipped font does not parse");
    Ok(())
}

/// Writes the three plots as PNG and SVG into `dir`: `path_top` (tool path
/// from above against the ideal circle), `path_error` (over time, per
/// method), `bus_load` (10 ms window, per method).
pub fn write_plots(dir: &Path, setup: &Setup, runs: &[MethodRun]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    register_font()?;
    let colours = [RED, BLUE, MAGENTA, RGBColor(230, 150, 20), CYAN];
    macro_rules! both {
        ($name:expr, $draw:expr) => {{
            let png = dir.join(format!("{}.png", $name));
            let svg = dir.join(format!("{}.svg", $name));
            {
                let root = BitMapBackend::new(&png, (1000, 700)).into_drawing_area();
                $draw(root).map_err(|e| anyhow::anyhow!("plot {}: {e}", $name))?;
            }
            {
                let root = SVGBackend::new(&svg, (1000, 700)).into_drawing_area();
                $draw(root).map_err(|e| anyhow::anyhow!("plot {}: {e}", $name))?;
            }
        }};
    }
    both!("path_top", |root| plots::path_top(
        root, setup, runs, &colours
    ));
    let err: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|r| {
            let s = &r.series;
            (
                r.report.name.clone(),
                s.t.iter()
                    .zip(&s.path_err)
                    .step_by(5)
                    .map(|(&t, &e)| (t, e * 1e3))
                    .collect(),
            )
        })
        .collect();
    both!("path_error", |root| plots::over_time(
        root,
        "Tool-path error of the simulated arm",
        "error [mm]",
        &err,
        &colours
    ));
    let load: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|r| {
            let m = r.bus.metrics();
            let w = m.bucket_ns() as f64 * 1e-9;
            let start = r.start_ns as f64 * 1e-9;
            (
                r.report.name.clone(),
                m.load_pct(10)
                    .iter()
                    .enumerate()
                    .map(|(k, &l)| ((k as f64 + 1.0) * w - start, l))
                    .filter(|p| p.0 >= 0.0)
                    .collect(),
            )
        })
        .collect();
    both!("bus_load", |root| plots::over_time(
        root,
        "Bus load (10 ms window), status frames included",
        "load [%]",
        &load,
        &colours
    ));
    Ok(())
}
