//! The native half of the Python package `you2me_bench` (`python/you2me_bench` is the other):
//! reading an ingested sequence into numpy arrays, reading its JPEG frames, resolving a split,
//! and scoring predictions held in memory with the runner's own code, so that
//! `you2me_bench.evaluate` and `you2me-bench eval --method external` cannot disagree.
//!
//! Every function releases the GIL while Rust works and turns a Rust error into
//! `you2me_bench.You2MeError` carrying the CLI's message. Arrays go out as float64 in C order
//! (`frames x joints x 3` for poses); NaN marks a number the file does not have.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::collections::BTreeMap;
use std::path::PathBuf;
use you2me_core::format::{frame_time_ns, load_images_of, load_sequence, SequenceData};
use you2me_core::{MethodId, Pose};
use you2me_eval::{PredictionFrame, Protocol};
use you2me_runner::{evaluate_method, EvalRequest, ExternalPredictions};

create_exception!(
    you2me_bench,
    You2MeError,
    PyException,
    "A you2me-bench error: bad input (naming the file, sequence or frame) or a failed run."
);

fn to_py(e: impl std::fmt::Display) -> PyErr {
    You2MeError::new_err(e.to_string())
}

/// `(frames, joints, 3)` of poses that all have `joints` joints.
fn poses_array<P: AsRef<[[f64; 3]]>>(
    what: &str,
    poses: &[P],
    joints: usize,
) -> Result<Array3<f64>, String> {
    if let Some(f) = poses.iter().position(|p| p.as_ref().len() != joints) {
        return Err(format!(
            "{what}, frame {}: {} joints, expected {joints}",
            f + 1,
            poses[f].as_ref().len()
        ));
    }
    let flat: Vec<f64> = poses
        .iter()
        .flat_map(|p| p.as_ref().iter().flatten().copied())
        .collect();
    Array3::from_shape_vec((poses.len(), joints, 3), flat).map_err(|e| e.to_string())
}

/// `(rows, width)` of equally long rows; `None` when a row differs.
fn rows_array<T: Copy>(rows: &[Vec<T>], width: usize) -> Option<Array2<T>> {
    if rows.iter().any(|r| r.len() != width) {
        return None;
    }
    let flat: Vec<T> = rows.iter().flatten().copied().collect();
    Array2::from_shape_vec((rows.len(), width), flat).ok()
}

/// The arrays of a loaded sequence, before they become Python objects (built without the GIL).
struct SequenceArrays {
    meta_json: String,
    wearer_released: Array3<f64>,
    wearer_person_centric: Array3<f64>,
    wearer_confidence: Option<Array2<f64>>,
    interactee_released: Option<Array3<f64>>,
    body_frame_origin: Array2<f64>,
    body_frame_axes: Array3<f64>,
    body_frame_scale: Vec<f64>,
    keypoints: Array3<f64>,
    openpose: Array2<f64>,
    openpose_people: Vec<i64>,
    homography: Array2<f64>,
    scene: Option<Array2<f32>>,
    timestamps_ns: Vec<u64>,
}

impl SequenceArrays {
    fn of(seq: &SequenceData) -> Result<SequenceArrays, String> {
        let j = seq.joint_set().len();
        let n = seq.frames();
        let meta_json = serde_json::to_string(&seq.meta).map_err(|e| e.to_string())?;
        let mut origin = Array2::from_elem((n, 3), f64::NAN);
        let mut axes = Array3::from_elem((n, 3, 3), f64::NAN);
        let mut scale = vec![f64::NAN; n];
        for (f, b) in seq.body_frames.iter().enumerate().take(n) {
            if let Some(b) = b {
                for a in 0..3 {
                    origin[[f, a]] = b.origin[a];
                    for c in 0..3 {
                        axes[[f, a, c]] = b.axes[a][c];
                    }
                }
                scale[f] = b.scale;
            }
        }
        let keypoints: Vec<Vec<f64>> = seq.keypoints.iter().map(|k| k.keypoints.clone()).collect();
        let keypoints = rows_array(&keypoints, 75)
            .and_then(|a| a.into_shape_with_order((n, 25, 3)).ok())
            .ok_or("a keypoints message does not hold 75 numbers")?;
        let openpose: Vec<Vec<f64>> = seq.keypoints.iter().map(|k| k.normalised()).collect();
        let homography_width = seq.homography.first().map_or(135, Vec::len);
        Ok(SequenceArrays {
            meta_json,
            wearer_released: poses_array("wearer (released)", &seq.wearer_released, j)?,
            wearer_person_centric: poses_array("wearer (person-centric)", &seq.wearer_pc, j)?,
            wearer_confidence: match &seq.wearer_confidence {
                Some(c) => {
                    Some(rows_array(c, j).ok_or("a confidence row without a value per joint")?)
                }
                None => None,
            },
            interactee_released: match &seq.interactee_released {
                Some(p) => Some(poses_array(
                    "interactee (released)",
                    p,
                    p.first().map_or(j, |x| x.len()),
                )?),
                None => None,
            },
            body_frame_origin: origin,
            body_frame_axes: axes,
            body_frame_scale: scale,
            keypoints,
            openpose: rows_array(&openpose, 50).ok_or("bad keypoints")?,
            openpose_people: seq
                .keypoints
                .iter()
                .map(|k| k.people.map_or(-1, i64::from))
                .collect(),
            homography: rows_array(&seq.homography, homography_width)
                .ok_or("homography stacks of different lengths")?,
            scene: match &seq.scene {
                Some(s) => Some(
                    rows_array(s, s.first().map_or(0, Vec::len))
                        .ok_or("scene features of different lengths")?,
                ),
                None => None,
            },
            timestamps_ns: (0..n)
                .map(|f| frame_time_ns(seq.first_frame as u32 + f as u32 + 1, seq.meta.fps))
                .collect(),
        })
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("meta_json", self.meta_json)?;
        d.set_item("wearer_released", self.wearer_released.into_pyarray(py))?;
        d.set_item(
            "wearer_person_centric",
            self.wearer_person_centric.into_pyarray(py),
        )?;
        d.set_item(
            "wearer_confidence",
            self.wearer_confidence.map(|a| a.into_pyarray(py)),
        )?;
        d.set_item(
            "interactee_released",
            self.interactee_released.map(|a| a.into_pyarray(py)),
        )?;
        d.set_item("body_frame_origin", self.body_frame_origin.into_pyarray(py))?;
        d.set_item("body_frame_axes", self.body_frame_axes.into_pyarray(py))?;
        d.set_item("body_frame_scale", self.body_frame_scale.into_pyarray(py))?;
        d.set_item("keypoints", self.keypoints.into_pyarray(py))?;
        d.set_item("openpose", self.openpose.into_pyarray(py))?;
        d.set_item("openpose_people", self.openpose_people.into_pyarray(py))?;
        d.set_item("homography", self.homography.into_pyarray(py))?;
        d.set_item("scene", self.scene.map(|a| a.into_pyarray(py)))?;
        d.set_item("timestamps_ns", self.timestamps_ns.into_pyarray(py))?;
        Ok(d)
    }
}

/// Every per-frame array of one ingested sequence file, and its metadata as JSON.
#[pyfunction]
fn read_sequence<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let arrays = py.detach(|| {
        let seq = load_sequence(&path).map_err(|e| e.to_string())?;
        SequenceArrays::of(&seq).map_err(|e| format!("{}: {e}", path.display()))
    });
    arrays.map_err(You2MeError::new_err)?.into_dict(py)
}

/// The JPEG bytes of the listed frames (1-based), in the order asked.
#[pyfunction]
fn read_images<'py>(
    py: Python<'py>,
    path: PathBuf,
    frames: Vec<usize>,
) -> PyResult<Vec<Bound<'py, PyBytes>>> {
    let images = py
        .detach(|| load_images_of(&path, &frames))
        .map_err(to_py)?;
    Ok(images.iter().map(|b| PyBytes::new(py, b)).collect())
}

/// The manifest of a data folder as JSON, and for each of its sequences (in manifest order)
/// `"train"`, `"test"`, `"both"` or `None` under the split `split` (as `train`/`eval` resolve it).
#[pyfunction]
fn read_dataset(
    py: Python<'_>,
    data_dir: PathBuf,
    split: String,
) -> PyResult<(String, String, Vec<Option<&'static str>>)> {
    py.detach(|| {
        let manifest = you2me_runner::read_manifest(&data_dir).map_err(to_py)?;
        let s = you2me_runner::resolve_split(&split, &manifest).map_err(to_py)?;
        let roles = manifest
            .sequences
            .iter()
            .map(|e| {
                match (
                    s.in_train(e.capture, &e.sequence),
                    s.in_test(e.capture, &e.sequence),
                ) {
                    (true, true) => Some("both"),
                    (true, false) => Some("train"),
                    (false, true) => Some("test"),
                    (false, false) => None,
                }
            })
            .collect();
        let json = serde_json::to_string(&manifest).map_err(to_py)?;
        Ok((json, s.label(), roles))
    })
}

/// One `{sequence: (frames, joints, 3) float64}` entry, copied out of numpy.
fn poses_of(sequence: &str, a: &PyReadonlyArray3<'_, f64>) -> PyResult<Vec<Pose>> {
    let shape = a.shape();
    if shape[2] != 3 {
        return Err(You2MeError::new_err(format!(
            "predictions[{sequence:?}]: shape {shape:?}, expected (frames, joints, 3)"
        )));
    }
    let view = a.as_array();
    Ok(view
        .outer_iter()
        .map(|frame| {
            frame
                .outer_iter()
                .map(|p| [p[0], p[1], p[2]])
                .collect::<Pose>()
        })
        .collect())
}

/// Score `predictions` as `eval --method external` scores the same numbers read from files:
/// the same runner, protocol, split, bootstrap and seed. Returns `metrics.json` as JSON and,
/// when `per_frame`, each sequence's per-frame per-joint errors (cm, NaN where excluded).
#[pyfunction]
#[pyo3(signature = (predictions, data_dir, protocol, frame, split, sequences, bootstrap, seed, name, per_frame))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    predictions: BTreeMap<String, PyReadonlyArray3<'py, f64>>,
    data_dir: PathBuf,
    protocol: &str,
    frame: &str,
    split: String,
    sequences: Option<Vec<String>>,
    bootstrap: u32,
    seed: u64,
    name: Option<String>,
    per_frame: bool,
) -> PyResult<(String, Option<Bound<'py, PyDict>>)> {
    let protocol = Protocol::parse(protocol)
        .ok_or_else(|| You2MeError::new_err(format!("protocol {protocol:?}: you2me or clean")))?;
    let frame = PredictionFrame::parse(frame).ok_or_else(|| {
        You2MeError::new_err(format!("frame {frame:?}: capture or person-centric"))
    })?;
    let mut poses = BTreeMap::new();
    for (sequence, a) in &predictions {
        poses.insert(sequence.clone(), poses_of(sequence, a)?);
    }
    let scored = py.detach(|| {
        let request = EvalRequest {
            data: &data_dir,
            method: MethodId::External,
            model: None,
            predictions: Some(ExternalPredictions::InMemory(poses)),
            protocols: vec![protocol],
            split: &split,
            sequences,
            ot_source: "openpose",
            prediction_frame: frame,
            bootstrap,
            seed,
            write_mcap: None,
            label: name,
        };
        let mut results = evaluate_method(&request).map_err(|e| e.to_string())?;
        let r = results.pop().ok_or("internal: no protocol was scored")?;
        let metrics = serde_json::to_string(&r.evaluation.metrics).map_err(|e| e.to_string())?;
        let errors = if per_frame {
            let mut out = Vec::new();
            for s in &r.evaluation.table.sequences {
                let values = s.errors_cm.to_vec().map_err(|e| e.to_string())?;
                let table = Array2::from_shape_vec((s.frames(), s.joints), values)
                    .map_err(|e| e.to_string())?;
                out.push((s.sequence.clone(), table));
            }
            Some(out)
        } else {
            None
        };
        Ok::<_, String>((metrics, errors))
    });
    let (metrics, errors) = scored.map_err(You2MeError::new_err)?;
    let errors = match errors {
        Some(list) => {
            let d = PyDict::new(py);
            for (sequence, table) in list {
                d.set_item(sequence, table.into_pyarray(py))?;
            }
            Some(d)
        }
        None => None,
    };
    Ok((metrics, errors))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("You2MeError", m.py().get_type::<You2MeError>())?;
    m.add("__version__", you2me_core::TOOL_VERSION)?;
    m.add_function(wrap_pyfunction!(read_sequence, m)?)?;
    m.add_function(wrap_pyfunction!(read_images, m)?)?;
    m.add_function(wrap_pyfunction!(read_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    Ok(())
}
