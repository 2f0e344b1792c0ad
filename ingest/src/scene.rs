//! The scene feature s_t, pluggable: the paper's ResNet-152 pool5 needs weights that cannot
//! be downloaded here, so the extractor is chosen per ingest (`--scene`):
//! * `thumbnail` (default): the built-in 8x8 grey thumbnail ([`jpeg::THUMBNAIL_EXTRACTOR`]);
//! * `gradients`: the built-in histograms of gradient orientations over a 4x4 grid
//!   ([`gradients::GRADIENTS_EXTRACTOR`], 128 values), which keep where edges are;
//! * `npy:DIR`: features computed elsewhere, `DIR/<sequence>.npy` of frames x D (rows are the
//!   sequence's frames; for raw recordings, the video's frames);
//! * `onnx:MODEL.onnx`: an image model run in pure Rust (tract), input 1x3xHxW float RGB in
//!   [0, 1] (H, W from the model, 224 when it leaves them open), output flattened.
//!
//! The MCAP records the extractor's name (`onnx:` names carry the model's sha256 prefix, so
//! features of different weights never mix) and its dimension.

use crate::error::{IngestError, Result};
use crate::{gradients, jpeg};
use opencv::core::{Mat, Size, Vector};
use opencv::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tract_onnx::prelude::*;

/// What `--scene` asked for.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum SceneSpec {
    #[default]
    Thumbnail,
    Gradients,
    Npy(PathBuf),
    Onnx(PathBuf),
}

impl SceneSpec {
    /// Whether the feature is computed here from the frames alone (no file or model given).
    pub fn is_built_in(&self) -> bool {
        matches!(self, SceneSpec::Thumbnail | SceneSpec::Gradients)
    }

    pub fn parse(s: &str) -> Result<SceneSpec> {
        if s == "thumbnail" {
            Ok(SceneSpec::Thumbnail)
        } else if s == "gradients" {
            Ok(SceneSpec::Gradients)
        } else if let Some(d) = s.strip_prefix("npy:") {
            Ok(SceneSpec::Npy(PathBuf::from(d)))
        } else if let Some(m) = s.strip_prefix("onnx:") {
            Ok(SceneSpec::Onnx(PathBuf::from(m)))
        } else {
            Err(IngestError::Usage(format!(
                "--scene {s}: expected thumbnail, gradients, npy:DIR or onnx:MODEL.onnx"
            )))
        }
    }
}

/// A loaded ONNX image model.
pub struct OnnxScene {
    plan: Arc<TypedRunnableModel>,
    height: usize,
    width: usize,
    dim: usize,
    name: String,
}

impl std::fmt::Debug for OnnxScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "OnnxScene({}, {}x{} -> {})",
            self.name, self.width, self.height, self.dim
        )
    }
}

/// Side used when a model leaves its input size open.
pub const DEFAULT_ONNX_SIDE: usize = 224;
/// Largest ONNX model file read.
pub const MAX_ONNX_BYTES: u64 = 2 << 30;

impl OnnxScene {
    pub fn load(path: &Path) -> Result<OnnxScene> {
        let bytes = crate::text::read_limited(path, MAX_ONNX_BYTES)?;
        let err = |e: TractError| IngestError::parse(path, format!("ONNX model: {e:#}"));
        let model = tract_onnx::onnx()
            .model_for_read(&mut std::io::Cursor::new(&bytes))
            .map_err(err)?;
        let fact = model.input_fact(0).map_err(err)?;
        let dim = |i: usize| -> Option<usize> {
            match fact.shape.dim(i)? {
                tract_onnx::tract_hir::infer::GenericFactoid::Only(d) => {
                    d.as_i64().map(|v| v as usize)
                }
                tract_onnx::tract_hir::infer::GenericFactoid::Any => None,
            }
        };
        if let Some(c) = dim(1) {
            if c != 3 {
                return Err(IngestError::parse(
                    path,
                    format!("ONNX model input has {c} channels; expected an RGB image 1x3xHxW"),
                ));
            }
        }
        let (height, width) = (
            dim(2).unwrap_or(DEFAULT_ONNX_SIDE),
            dim(3).unwrap_or(DEFAULT_ONNX_SIDE),
        );
        let plan = model
            .with_input_fact(0, f32::fact([1, 3, height, width]).into())
            .map_err(err)?
            .into_optimized()
            .map_err(err)?
            .into_runnable()
            .map_err(err)?;
        let sha = you2me_core::manifest::hex(&<sha2::Sha256 as sha2::Digest>::digest(&bytes));
        let file = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let mut s = OnnxScene {
            plan,
            height,
            width,
            dim: 0,
            name: format!("onnx:{file}#{}", &sha[..12]),
        };
        // one run on a grey frame fixes the output dimension and proves the model runs
        let probe = Mat::new_rows_cols_with_default(
            height as i32,
            width as i32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(128.0),
        )
        .map_err(|e| IngestError::parse(path, e.to_string()))?;
        s.dim = s
            .run(&probe)
            .map_err(|m| IngestError::parse(path, format!("ONNX model: {m}")))?
            .len();
        if s.dim == 0 {
            return Err(IngestError::parse(path, "ONNX model gives an empty output"));
        }
        Ok(s)
    }

    /// Run the model on a BGR frame (resized to the model's input, RGB, [0, 1], NCHW).
    pub fn run(&self, bgr: &Mat) -> std::result::Result<Vec<f32>, String> {
        let mut resized = Mat::default();
        opencv::imgproc::resize(
            bgr,
            &mut resized,
            Size::new(self.width as i32, self.height as i32),
            0.0,
            0.0,
            opencv::imgproc::INTER_AREA,
        )
        .map_err(|e| e.to_string())?;
        let (h, w) = (self.height, self.width);
        let bytes = resized.data_bytes().map_err(|e| e.to_string())?;
        if bytes.len() != h * w * 3 {
            return Err(format!(
                "frame with {} bytes after resizing, expected {}",
                bytes.len(),
                h * w * 3
            ));
        }
        let mut chw = vec![0f32; 3 * h * w];
        for y in 0..h {
            for x in 0..w {
                let p = &bytes[(y * w + x) * 3..(y * w + x) * 3 + 3];
                for c in 0..3 {
                    // BGR in memory, RGB planes out
                    chw[(c * h + y) * w + x] = p[2 - c] as f32 / 255.0;
                }
            }
        }
        let input = Tensor::from_shape(&[1, 3, h, w], &chw).map_err(|e| format!("{e:#}"))?;
        let out = self
            .plan
            .run(tvec!(input.into_tvalue()))
            .map_err(|e| format!("{e:#}"))?;
        let view = out[0]
            .to_plain_array_view::<f32>()
            .map_err(|e| format!("{e:#}"))?;
        let v: Vec<f32> = view.iter().copied().collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err("the model gave a non-finite feature".into());
        }
        Ok(v)
    }
}

/// A scene extractor ready for one ingest run.
#[derive(Debug, Clone, Default)]
pub enum Scene {
    #[default]
    Thumbnail,
    Gradients,
    Npy(PathBuf),
    Onnx(Arc<OnnxScene>),
}

impl Scene {
    pub fn load(spec: &SceneSpec) -> Result<Scene> {
        Ok(match spec {
            SceneSpec::Thumbnail => Scene::Thumbnail,
            SceneSpec::Gradients => Scene::Gradients,
            SceneSpec::Npy(dir) => {
                if !dir.is_dir() {
                    return Err(IngestError::parse(dir, "--scene npy:DIR: not a folder"));
                }
                Scene::Npy(dir.clone())
            }
            SceneSpec::Onnx(p) => Scene::Onnx(Arc::new(OnnxScene::load(p)?)),
        })
    }

    /// Part of a sequence's input hash: what is extracted, with what. Imported features add
    /// their file's size and mtime, so an updated `.npy` is ingested again on a rerun.
    pub fn fingerprint(&self, sequence: &str) -> String {
        match self {
            Scene::Thumbnail => jpeg::THUMBNAIL_EXTRACTOR.to_string(),
            Scene::Gradients => gradients::GRADIENTS_EXTRACTOR.to_string(),
            Scene::Npy(d) => {
                let md = std::fs::metadata(d.join(format!("{sequence}.npy"))).ok();
                let mtime = md
                    .as_ref()
                    .and_then(|m| m.modified().ok())
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
                format!("npy:{}|{:?}|{mtime:?}", d.display(), md.map(|m| m.len()))
            }
            Scene::Onnx(m) => m.name.clone(),
        }
    }

    /// The per-sequence extractor: an imported file is opened and checked here, and its rows
    /// are read one by one as the frames are written.
    pub fn for_sequence(&self, sequence: &str, frames: usize) -> Result<SequenceScene> {
        Ok(match self {
            Scene::Thumbnail => SequenceScene::Thumbnail,
            Scene::Gradients => SequenceScene::Gradients,
            Scene::Onnx(m) => SequenceScene::Onnx(m.clone()),
            Scene::Npy(dir) => {
                let path = dir.join(format!("{sequence}.npy"));
                let rows = you2me_features::NpyRows::open(&path)
                    .map_err(|e| crate::error::feature_err(&path, e))?;
                if rows.rows() != frames {
                    return Err(IngestError::parse(
                        &path,
                        format!("{} rows, but the sequence has {frames} frames", rows.rows()),
                    ));
                }
                let file = path
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default();
                SequenceScene::Rows {
                    rows,
                    name: format!("npy:{file}"),
                }
            }
        })
    }
}

/// A built-in descriptor of a JPEG frame, and of a decoded one.
type BuiltInOfJpeg = fn(&Path, &[u8]) -> Result<Vec<f32>>;
type BuiltInOfBgr = fn(&Mat) -> std::result::Result<Vec<f32>, String>;

/// The scene extractor of one sequence.
pub enum SequenceScene {
    Thumbnail,
    Gradients,
    Onnx(Arc<OnnxScene>),
    Rows {
        rows: you2me_features::NpyRows,
        name: String,
    },
}

impl SequenceScene {
    /// Name recorded in the MCAP (per message and in the metadata).
    pub fn name(&self) -> &str {
        match self {
            SequenceScene::Thumbnail => jpeg::THUMBNAIL_EXTRACTOR,
            SequenceScene::Gradients => gradients::GRADIENTS_EXTRACTOR,
            SequenceScene::Onnx(m) => &m.name,
            SequenceScene::Rows { name, .. } => name,
        }
    }

    pub fn dim(&self) -> usize {
        match self {
            SequenceScene::Thumbnail => 64,
            SequenceScene::Gradients => gradients::GRADIENTS_DIM,
            SequenceScene::Onnx(m) => m.dim,
            SequenceScene::Rows { rows, .. } => rows.cols(),
        }
    }

    /// Whether [`Self::of_frame`] needs the decoded pixels (the caller can skip a decode).
    pub fn needs_pixels(&self) -> bool {
        matches!(self, SequenceScene::Onnx(_))
    }

    /// s_t of one frame (`index` 0-based into the npy rows). `jpeg` is used by the built-in
    /// descriptors when given (reduced DCT decode); otherwise `bgr` is.
    pub fn of_frame(
        &self,
        index: usize,
        jpeg: Option<(&Path, &[u8])>,
        bgr: Option<&Mat>,
    ) -> Result<Vec<f32>> {
        let frame_err =
            |m: String| IngestError::Usage(format!("frame {}: scene feature: {m}", index + 1));
        match self {
            SequenceScene::Rows { rows, .. } => rows
                .row(index)
                .map_err(|e| crate::error::feature_err(rows.path(), e)),
            SequenceScene::Thumbnail | SequenceScene::Gradients => {
                let (of_jpeg, of_bgr): (BuiltInOfJpeg, BuiltInOfBgr) = match self {
                    SequenceScene::Thumbnail => (jpeg::thumbnail_feature, jpeg::thumbnail_from_bgr),
                    _ => (gradients::gradient_feature, gradients::gradients_from_bgr),
                };
                match (jpeg, bgr) {
                    (Some((path, bytes)), _) => of_jpeg(path, bytes),
                    (None, Some(m)) => of_bgr(m).map_err(frame_err),
                    (None, None) => Err(frame_err("no pixels".into())),
                }
            }
            SequenceScene::Onnx(m) => {
                let decoded;
                let img = match (bgr, jpeg) {
                    (Some(b), _) => b,
                    (None, Some((path, bytes))) => {
                        decoded = opencv::imgcodecs::imdecode(
                            &Vector::<u8>::from_slice(bytes),
                            opencv::imgcodecs::IMREAD_COLOR,
                        )
                        .map_err(|e| IngestError::parse(path, format!("corrupt JPEG: {e}")))?;
                        if decoded.empty() {
                            return Err(IngestError::parse(
                                path,
                                "corrupt JPEG: OpenCV could not decode it",
                            ));
                        }
                        &decoded
                    }
                    (None, None) => return Err(frame_err("no pixels".into())),
                };
                m.run(img).map_err(frame_err)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/onnx/tiny_scene.onnx")
    }

    #[test]
    fn the_tiny_onnx_model_gives_the_reference_output() {
        // tests/fixtures/onnx/make_tiny.py: Conv(3->4, 3x3, stride 2) + ReLU + global average
        // pool over a 1x3x32x32 input; the expected values are from its numpy reference
        // (onnxruntime agrees to 4.5e-8).
        let m = OnnxScene::load(&fixture()).unwrap();
        assert_eq!((m.height, m.width, m.dim), (32, 32, 4));
        assert!(m.name.starts_with("onnx:tiny_scene.onnx#"));
        // a BGR frame whose RGB planes are ((c*7 + y*3 + x) % 17) / 16 cannot be made exact in
        // u8 / 255, so feed the model directly through the same tensor path
        let (h, w) = (32usize, 32usize);
        let chw: Vec<f32> = (0..3 * h * w)
            .map(|i| {
                let (c, y, x) = (i / (h * w), (i / w) % h, i % w);
                ((c * 7 + y * 3 + x) % 17) as f32 / 16.0
            })
            .collect();
        let input = Tensor::from_shape(&[1, 3, h, w], &chw).unwrap();
        let out = m.plan.run(tvec!(input.into_tvalue())).unwrap();
        let v: Vec<f32> = out[0]
            .to_plain_array_view::<f32>()
            .unwrap()
            .iter()
            .copied()
            .collect();
        let want = [0.150_027_78_f32, 0.205_888_9, 0.290_277_78, 0.461_333_33];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{v:?}");
        }
        // a black frame gives relu(bias) = [0, 0, 0.05, 0.15]
        let black = Mat::new_rows_cols_with_default(
            48,
            64,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(0.0),
        )
        .unwrap();
        let v = m.run(&black).unwrap();
        for (a, b) in v.iter().zip([0.0f32, 0.0, 0.05, 0.15]) {
            assert!((a - b).abs() < 1e-6, "{v:?}");
        }
    }

    #[test]
    fn a_broken_model_is_an_error_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("broken.onnx");
        let mut bytes = std::fs::read(fixture()).unwrap();
        bytes.truncate(bytes.len() / 2);
        std::fs::write(&p, &bytes).unwrap();
        let e = OnnxScene::load(&p).unwrap_err().to_string();
        assert!(e.contains("broken.onnx"), "{e}");
        assert!(SceneSpec::parse("resnet").is_err());
        assert_eq!(SceneSpec::parse("gradients").unwrap(), SceneSpec::Gradients);
        assert_eq!(
            SceneSpec::parse("npy:x").unwrap(),
            SceneSpec::Npy("x".into())
        );
    }
}
