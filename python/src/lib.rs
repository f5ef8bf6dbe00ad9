//! The `mdlg` Python module's Rust side (`mdlg._mdlg`): encoding and
//! decoding with the workspace's `mdlg-core` and `mdlg-wire`, numpy in and
//! out. Every Rust error becomes a `ValueError` (bad values, shapes, files)
//! or a `TypeError` (wrong types) carrying its message; nothing panics on
//! any input. Encoding releases the GIL.
#![forbid(unsafe_code)]

use std::time::Instant;

use mdlg_baselines::tally::{ErrorStats, FrameTally};
use mdlg_core::encoder::{encode_parallel, play, Effort, EncoderParams, Spans};
use mdlg_core::poly::Continuity;
use mdlg_core::stream::{member_iter, Row, StartRecord};
use mdlg_core::Trajectory;
use mdlg_wire::candump::{parse_line, write_line};
use mdlg_wire::msg::{decode as decode_msg, pack_stream_with, Message, Packing, SegmentReader};
use mdlg_wire::FdFrame;
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An encoded trajectory: its CAN-FD frames and the figures `mdlg encode
/// --json` prints.
#[pyclass(module = "mdlg")]
struct Stream {
    frames: Vec<FdFrame>,
    stats: Stats,
}

/// The figures of one encoding, measured on its frames as a joint decodes
/// them.
#[derive(Clone, Copy)]
struct Stats {
    joints: usize,
    samples: usize,
    duration_s: f64,
    segments: usize,
    rows: usize,
    frames: usize,
    payload_bytes: usize,
    wire_bits_exact: u64,
    wire_bits_worst: u64,
    stream_bits: u64,
    max_abs_err_rad: f64,
    rms_err_rad: f64,
    encode_seconds: f64,
}

#[pymethods]
impl Stream {
    /// The frames, in sending order, as `(can_id, payload bytes)`.
    #[getter]
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items: Vec<(u16, Bound<'py, PyBytes>)> = self
            .frames
            .iter()
            .map(|f| (f.id(), PyBytes::new(py, f.data())))
            .collect();
        PyList::new(py, items)
    }

    /// The same fields as `mdlg encode --json`.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.stats;
        let d = PyDict::new(py);
        d.set_item("joints", s.joints)?;
        d.set_item("samples", s.samples)?;
        d.set_item("duration_s", s.duration_s)?;
        d.set_item("segments", s.segments)?;
        d.set_item("rows", s.rows)?;
        let rt = PyDict::new(py);
        rt.set_item("frames", s.frames)?;
        rt.set_item("payload_bytes", s.payload_bytes)?;
        rt.set_item("wire_bits_exact", s.wire_bits_exact)?;
        rt.set_item("wire_bits_worst", s.wire_bits_worst)?;
        d.set_item("realtime", rt)?;
        let setup = PyDict::new(py);
        setup.set_item("frames", 0)?;
        setup.set_item("payload_bytes", 0)?;
        setup.set_item("wire_bits_exact", 0)?;
        d.set_item("setup", setup)?;
        let atoms = PyDict::new(py);
        atoms.set_item("offered", false)?;
        atoms.set_item("used", false)?;
        atoms.set_item("atom_blocks", 0)?;
        d.set_item("atoms", atoms)?;
        d.set_item("stream_bits", s.stream_bits)?;
        d.set_item("max_abs_err_rad", s.max_abs_err_rad)?;
        d.set_item("rms_err_rad", s.rms_err_rad)?;
        d.set_item("encode_seconds", s.encode_seconds)?;
        Ok(d)
    }

    /// Writes the frames as a candump log on `can0`, 1 ms apart: what
    /// `mdlg encode -o` writes for the same input and options.
    fn to_candump(&self, path: std::path::PathBuf) -> PyResult<()> {
        let mut text = String::new();
        for (i, f) in self.frames.iter().enumerate() {
            write_line(&mut text, i as u64 * 1000, "can0", f).map_err(value_err)?;
            text.push('\n');
        }
        std::fs::write(&path, text).map_err(|e| value_err(format!("{}: {e}", path.display())))
    }

    fn __repr__(&self) -> String {
        format!(
            "Stream({} frames, {} payload bytes, {} wire bits, max error {:.3e} rad)",
            self.stats.frames,
            self.stats.payload_bytes,
            self.stats.wire_bits_exact,
            self.stats.max_abs_err_rad
        )
    }
}

fn continuity(name: &str) -> PyResult<Continuity> {
    match name {
        "c0" => Ok(Continuity::C0),
        "c1" => Ok(Continuity::C1),
        "c2" => Ok(Continuity::C2),
        _ => Err(value_err(format!(
            "continuity `{name}`: expected c0, c1 or c2"
        ))),
    }
}

/// The start record and rows that segment frames carry (other frames are
/// skipped; a segment frame that does not decode is an error).
fn stream_of(frames: &[FdFrame]) -> Result<(StartRecord, Vec<Row>), String> {
    let mut rd = SegmentReader::new();
    let mut start = None;
    let mut rows = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if let Ok(Message::Segments(s)) = decode_msg(f) {
            rd.read(&s, |st| start = Some(*st), |r| rows.push(*r))
                .map_err(|e| format!("frame {}: {e}", i + 1))?;
        }
    }
    let start = start.ok_or("no start record in the frames")?;
    Ok((start, rows))
}

/// Encodes a trajectory: sample times `t` \[s\] of shape (n,), positions
/// `q` \[rad\] of shape (n, joints), float64 or float32; at most `tol` rad
/// from every sample after decoding.
#[pyfunction]
#[pyo3(signature = (t, q, tol, continuity="c1", effort="best", spans="best", laws=true, warps=true))]
#[allow(clippy::too_many_arguments)]
fn encode(
    py: Python<'_>,
    t: PyArrayLike1<'_, f64, AllowTypeChange>,
    q: PyArrayLike2<'_, f64, AllowTypeChange>,
    tol: f64,
    continuity: &str,
    effort: &str,
    spans: &str,
    laws: bool,
    warps: bool,
) -> PyResult<Stream> {
    let (times, cols) = columns(&t, &q)?;
    let params = EncoderParams {
        tol,
        continuity: self::continuity(continuity)?,
        effort: match effort {
            "best" => Effort::Best,
            "fast" => Effort::Fast,
            _ => {
                return Err(value_err(format!(
                    "effort `{effort}`: expected best or fast"
                )))
            }
        },
        spans: match spans {
            "best" => Spans::Best,
            "shared" => Spans::Shared,
            "per-joint" => Spans::PerJoint,
            _ => {
                return Err(value_err(format!(
                    "spans `{spans}`: expected best, shared or per-joint"
                )))
            }
        },
        laws,
        warps,
        ..EncoderParams::DEFAULT
    };
    py.detach(move || encode_inner(times, cols, &params))
        .map_err(value_err)
}

/// `t` (n,) and `q` (n, joints) as a time vector and joint columns.
fn columns(
    t: &PyArrayLike1<'_, f64, AllowTypeChange>,
    q: &PyArrayLike2<'_, f64, AllowTypeChange>,
) -> PyResult<(Vec<f64>, Vec<Vec<f64>>)> {
    let t = t.as_array();
    let q = q.as_array();
    let (n, joints) = q.dim();
    if t.len() != n {
        return Err(value_err(format!(
            "t has {} samples, q has {n} rows: q must be (len(t), joints)",
            t.len()
        )));
    }
    let times: Vec<f64> = t.iter().copied().collect();
    let cols: Vec<Vec<f64>> = (0..joints).map(|j| q.column(j).to_vec()).collect();
    Ok((times, cols))
}

fn encode_inner(times: Vec<f64>, cols: Vec<Vec<f64>>, p: &EncoderParams) -> Result<Stream, String> {
    let traj = Trajectory::new(times, cols).map_err(|e| e.to_string())?;
    let clock = Instant::now();
    // The full search's independent searches on every core: the same
    // stream as one thread, bit for bit.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let enc = encode_parallel(&traj, p, threads).map_err(|e| e.to_string())?;
    let encode_seconds = clock.elapsed().as_secs_f64();
    let mut frames = Vec::new();
    pack_stream_with(&enc.start, &enc.rows, Packing::Full, |f| frames.push(f))
        .map_err(|e| e.to_string())?;
    // Measured on the frames, as a joint decodes them.
    let (start, rows) = stream_of(&frames)?;
    let rebuilt = play(&start, &rows, traj.times()[0], traj.times());
    let err = ErrorStats::between(&traj, &rebuilt);
    let tally = FrameTally::of(&frames);
    let stats = Stats {
        joints: traj.joints(),
        samples: traj.len(),
        duration_s: traj.duration(),
        segments: enc
            .rows
            .iter()
            .map(|r| member_iter(r.members, enc.start.config.joints).count())
            .sum(),
        rows: enc.rows.len(),
        frames: frames.len(),
        payload_bytes: tally.payload_bytes as usize,
        wire_bits_exact: tally.wire_bits_exact,
        wire_bits_worst: tally.wire_bits_worst,
        stream_bits: enc.bits(),
        max_abs_err_rad: err.max(),
        rms_err_rad: err.rms(),
        encode_seconds,
    };
    Ok(Stream { frames, stats })
}

fn frames_of(obj: &Bound<'_, PyAny>) -> PyResult<Vec<FdFrame>> {
    if let Ok(s) = obj.extract::<PyRef<'_, Stream>>() {
        return Ok(s.frames.clone());
    }
    if let Ok(path) = obj.extract::<std::path::PathBuf>() {
        return Ok(read_log(&path)?.into_iter().map(|(_, f)| f).collect());
    }
    let items: Vec<(u16, Vec<u8>)> = obj.extract().map_err(|_| {
        PyTypeError::new_err(
            "frames: expected a Stream, a candump path or a list of (can_id, bytes)",
        )
    })?;
    items
        .into_iter()
        .enumerate()
        .map(|(i, (id, data))| {
            FdFrame::new(id, &data).map_err(|e| value_err(format!("frame {}: {e}", i + 1)))
        })
        .collect()
}

fn read_log(path: &std::path::Path) -> PyResult<Vec<(u64, FdFrame)>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| value_err(format!("{}: {e}", path.display())))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let (t, _, f) = parse_line(l)
                .map_err(|e| value_err(format!("{}:{}: {e}", path.display(), i + 1)))?;
            Ok((t, f))
        })
        .collect()
}

/// Rebuilds the trajectory from `frames` (a `Stream`, a candump log's path
/// or a list of `(can_id, bytes)`) at the times `t` \[s, from the first
/// sample\], as a joint decodes it: an array of shape (len(t), joints).
/// After the stream's end each joint holds its end state.
#[pyfunction]
fn decode<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    t: PyArrayLike1<'py, f64, AllowTypeChange>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let frames = frames_of(frames)?;
    let t = t.as_array();
    let mut times: Vec<f64> = t.iter().copied().collect();
    if times.iter().any(|x| !x.is_finite()) {
        return Err(value_err("t: every time must be finite"));
    }
    // The decoder samples sorted times; the caller's order is restored.
    let mut order: Vec<usize> = (0..times.len()).collect();
    order.sort_by(|&a, &b| times[a].total_cmp(&times[b]));
    let sorted: Vec<f64> = order.iter().map(|&i| times[i]).collect();
    let (start, rows) = stream_of(&frames).map_err(value_err)?;
    let rebuilt = play(&start, &rows, 0.0, &sorted);
    let joints = rebuilt.len();
    let mut out = Array2::<f64>::zeros((times.len(), joints));
    for (k, &i) in order.iter().enumerate() {
        for j in 0..joints {
            out[(i, j)] = rebuilt[j][k];
        }
    }
    times.clear();
    Ok(out.into_pyarray(py))
}

/// A candump log's frames as `(time_us, can_id, bytes)`.
#[pyfunction]
fn read_candump<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<Vec<(u64, u16, Bound<'py, PyBytes>)>> {
    Ok(read_log(&path)?
        .into_iter()
        .map(|(t, f)| (t, f.id(), PyBytes::new(py, f.data())))
        .collect())
}

/// MDLg and every baseline (PVT, piecewise Chebyshev, B-spline, decimated
/// set-points) on one trajectory at each tolerance of `tols`, each measured
/// on its own decoded frames: the rows of `mdlg compare`, one dict per
/// (tol, method) with `tol`, `method`, `numbers`, `frames`,
/// `payload_bytes`, `wire_bits`, `max_err_rad` and, for a method that
/// cannot carry the trajectory, `error` (then the counts are 0).
#[pyfunction]
fn compare<'py>(
    py: Python<'py>,
    t: PyArrayLike1<'py, f64, AllowTypeChange>,
    q: PyArrayLike2<'py, f64, AllowTypeChange>,
    tols: Vec<f64>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let (times, cols) = columns(&t, &q)?;
    let traj = Trajectory::new(times, cols).map_err(value_err)?;
    let mut rows = Vec::new();
    for tol in tols {
        let figs = py
            .detach(|| mdlg_baselines::compare(&traj, tol))
            .map_err(|e| value_err(format!("tol {tol}: {e:#}")))?;
        rows.extend(figs.into_iter().map(|f| (tol, f)));
    }
    rows.into_iter()
        .map(|(tol, f)| {
            let d = PyDict::new(py);
            d.set_item("tol", tol)?;
            d.set_item("method", f.method)?;
            d.set_item("numbers", f.numbers)?;
            d.set_item("frames", f.frames)?;
            d.set_item("payload_bytes", f.payload_bytes)?;
            d.set_item("wire_bits", f.wire_bits)?;
            d.set_item("max_err_rad", f.max_err_rad)?;
            if let Some(e) = f.error {
                d.set_item("error", e)?;
            }
            Ok(d)
        })
        .collect()
}

#[pymodule]
fn _mdlg(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Stream>()?;
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(decode, m)?)?;
    m.add_function(wrap_pyfunction!(read_candump, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    Ok(())
}
