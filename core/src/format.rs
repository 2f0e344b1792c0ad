//! The MCAP layout of one ingested sequence (documented for users in `docs/FORMAT.md`).
//!
//! Ingest writes it with [`SequenceWriter`]; methods and evaluation read it with
//! [`load_sequence`]. Exact numbers travel as JSON (`serde_json` with round-trip floats, so an
//! f64 comes back bit-identical); NaN, which JSON cannot carry, is written as `null`.
//! Viewer channels use Foxglove's well-known schemas (`foxglove.CompressedImage`,
//! `foxglove.SceneUpdate`) in their JSON encoding.

use crate::error::{CoreError, Result};
use crate::frame::BodyFrame;
use crate::sequence::{Activity, Capture};
use crate::skeleton::{unflatten, JointSet, Pose};
use base64::Engine;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub mod topics {
    /// Wearer pose in the person-centric frame (exact, for training and clean scoring).
    pub const WEARER_PERSON_CENTRIC: &str = "/wearer/pose_person_centric";
    /// Wearer pose exactly as released (the original scoring needs it).
    pub const WEARER_RELEASED: &str = "/wearer/pose_released";
    /// Interactee 3D pose as released (Kinect `gt-interactee`, the other Panoptic body).
    pub const INTERACTEE_RELEASED: &str = "/interactee/pose_released";
    /// The interactee's OpenPose BODY_25 detection in the ego frame.
    pub const INTERACTEE_KEYPOINTS: &str = "/interactee/keypoints_2d";
    /// The 135-number homography stack of the frame.
    pub const HOMOGRAPHY: &str = "/camera/homography";
    /// The scene feature s_t.
    pub const SCENE_FEATURE: &str = "/camera/scene_feature";
    /// The ego frame, JPEG passed through.
    pub const IMAGE: &str = "/camera/image";
    /// Both skeletons for 3D viewers.
    pub const SCENE: &str = "/viz/skeletons";
}

pub const SCHEMA_POSE: &str = "you2me.Pose3D";
pub const SCHEMA_KEYPOINTS: &str = "you2me.Keypoints2D";
pub const SCHEMA_HOMOGRAPHY: &str = "you2me.HomographyStack";
pub const SCHEMA_SCENE_FEATURE: &str = "you2me.SceneFeature";
pub const METADATA_NAME: &str = "you2me.sequence";

/// Nanoseconds of frame `n` (1-based) at 30 fps; frame 1 is at t = 0.
pub fn frame_time_ns(frame: u32, fps: f64) -> u64 {
    ((frame.saturating_sub(1)) as f64 * 1e9 / fps).round() as u64
}

fn to_nullable(values: &[f64]) -> Vec<Option<f64>> {
    values
        .iter()
        .map(|v| if v.is_finite() { Some(*v) } else { None })
        .collect()
}

fn from_nullable(values: &[Option<f64>]) -> Vec<f64> {
    values.iter().map(|v| v.unwrap_or(f64::NAN)).collect()
}

/// `you2me.Pose3D`: one skeleton of one frame.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseMsg {
    pub frame: u32,
    pub joint_set: JointSet,
    /// `released` or `person_centric`.
    pub coordinates: String,
    /// 3J numbers, x y z per joint; `null` where the value is not a number.
    pub positions: Vec<Option<f64>>,
    /// Per-joint confidence where the capture has one (Panoptic; < 0 = invalid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<Vec<f64>>,
    /// For person-centric poses: the transform from released coordinates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_frame: Option<BodyFrame>,
    /// Panoptic body id this pose came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_id: Option<i64>,
}

/// `you2me.Keypoints2D`: the chosen interactee detection.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KeypointsMsg {
    pub frame: u32,
    pub image_width: u32,
    pub image_height: u32,
    /// People in the OpenPose file; `None` when the file was missing.
    pub people: Option<u32>,
    /// Index of the chosen detection in `people`.
    pub chosen: Option<u32>,
    /// 75 numbers (x, y, confidence) in pixels of the frame; zeros when undetected.
    pub keypoints: Vec<f64>,
}

impl KeypointsMsg {
    /// o_t: 50 numbers, x / width and y / height, 0 for undetected joints (paper, Sec. 3.3).
    pub fn normalised(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(50);
        for k in self.keypoints.chunks_exact(3) {
            if k[2] > 0.0 {
                out.push(k[0] / self.image_width as f64);
                out.push(k[1] / self.image_height as f64);
            } else {
                out.push(0.0);
                out.push(0.0);
            }
        }
        out
    }
    /// Fraction of the 25 keypoints that were detected.
    pub fn visible_fraction(&self) -> f64 {
        self.keypoints
            .chunks_exact(3)
            .filter(|k| k[2] > 0.0)
            .count() as f64
            / 25.0
    }
}

/// `you2me.HomographyStack`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HomographyMsg {
    pub frame: u32,
    /// `shipped`, `recomputed`, or `identity` (no file existed for this frame).
    pub source: String,
    /// 135 numbers: 15 pairwise homographies oldest first, each column-major, H11 = 1.
    pub values: Vec<f64>,
}

/// `you2me.SceneFeature`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SceneFeatureMsg {
    pub frame: u32,
    pub extractor: String,
    pub values: Vec<f32>,
}

/// How the Panoptic camera wearer was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WearerChoice {
    /// Panoptic body id of the wearer.
    pub body_id: i64,
    /// Body id of the interactee.
    pub interactee_id: Option<i64>,
    /// `override` (from --wearer-map) or the automatic rule's name.
    pub rule: String,
    /// Score margin of the rule (larger = clearer); `None` for overrides.
    pub score: Option<f64>,
    /// Human-readable detail.
    pub detail: String,
}

/// The metadata record of a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceMeta {
    pub sequence: String,
    pub capture: Capture,
    pub activity: Activity,
    pub frames: u32,
    pub fps: f64,
    pub image_width: u32,
    pub image_height: u32,
    pub has_interactee_3d: bool,
    pub has_images: bool,
    pub homography_layout: String,
    pub scene_extractor: Option<String>,
    pub scene_dim: Option<u32>,
    pub openpose_scale: String,
    pub wearer: Option<WearerChoice>,
    /// sha256 over each group of source files (e.g. `frames`, `gt-egopose`).
    pub source_hashes: BTreeMap<String, String>,
    pub warnings: Vec<String>,
    pub tool_version: String,
    /// How a raw, unsynchronised recording was aligned (absent for release sequences).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sync: Option<SyncInfo>,
}

/// The alignment of a raw recording's skeleton stream to its video:
/// `skeleton_s = offset_s + rate * video_s`, video frame i (0-based) at `i / fps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyncInfo {
    pub offset_s: f64,
    pub rate: f64,
    /// `estimated` (camera vs trunk rotation correlation) or `override` (--offset).
    pub method: String,
    /// Normalised correlation at the estimate (also computed for overrides).
    pub confidence: Option<f64>,
    /// Best over second-best separated correlation peak (estimates only).
    pub peak_ratio: Option<f64>,
    /// The video file, relative to the sequence folder.
    pub video: String,
    /// Frames the video holds.
    pub video_frames: u32,
    /// The video frame (0-based) that became frame 1 of this sequence.
    pub first_video_frame: u32,
}

/// Everything written for one frame.
pub struct FrameRecord<'a> {
    pub frame: u32,
    pub wearer_released: &'a [[f64; 3]],
    pub wearer_confidence: Option<&'a [f64]>,
    pub wearer_body_id: Option<i64>,
    pub interactee_released: Option<&'a [[f64; 3]]>,
    pub interactee_confidence: Option<&'a [f64]>,
    pub interactee_body_id: Option<i64>,
    pub keypoints: &'a KeypointsMsg,
    pub homography: &'a HomographyMsg,
    pub scene: Option<(&'a str, &'a [f32])>,
    pub jpeg: Option<&'a [u8]>,
}

struct Channels {
    wearer_pc: u16,
    wearer: u16,
    interactee: u16,
    keypoints: u16,
    homography: u16,
    scene_feature: u16,
    image: u16,
    scene: u16,
}

/// Writes one sequence to `<target>.<pid>.tmp` and renames it to `target` in [`finish`](Self::finish).
pub struct SequenceWriter {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: Channels,
    capture: Capture,
    fps: f64,
    tmp: PathBuf,
    target: PathBuf,
    sequence: u32,
}

fn mcap_err(path: &Path, e: mcap::McapError) -> CoreError {
    CoreError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn json_schema(title: &str, properties: serde_json::Value) -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
    }))
    .unwrap_or_default()
}

impl SequenceWriter {
    pub fn create(target: &Path, capture: Capture, fps: f64) -> Result<Self> {
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(|e| CoreError::io(parent, e))?;
        }
        let tmp = crate::atomic::temp_path(target);
        let file = File::create(&tmp).map_err(|e| CoreError::io(&tmp, e))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("you2me")
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(&tmp, e))?;
        let num_array = serde_json::json!({"type": "array", "items": {"type": ["number", "null"]}});
        let pose_schema = json_schema(
            SCHEMA_POSE,
            serde_json::json!({
                "frame": {"type": "integer"}, "joint_set": {"type": "string"},
                "coordinates": {"type": "string"}, "positions": num_array,
                "confidence": num_array, "body_frame": {"type": "object"}, "body_id": {"type": "integer"}
            }),
        );
        let kp_schema = json_schema(
            SCHEMA_KEYPOINTS,
            serde_json::json!({
                "frame": {"type": "integer"}, "image_width": {"type": "integer"},
                "image_height": {"type": "integer"}, "people": {"type": ["integer", "null"]},
                "chosen": {"type": ["integer", "null"]}, "keypoints": num_array
            }),
        );
        let h_schema = json_schema(
            SCHEMA_HOMOGRAPHY,
            serde_json::json!({"frame": {"type": "integer"}, "source": {"type": "string"}, "values": num_array}),
        );
        let s_schema = json_schema(
            SCHEMA_SCENE_FEATURE,
            serde_json::json!({"frame": {"type": "integer"}, "extractor": {"type": "string"}, "values": num_array}),
        );
        let img_schema = json_schema(
            "foxglove.CompressedImage",
            serde_json::json!({
                "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"}
            }),
        );
        let scene_schema = json_schema(
            "foxglove.SceneUpdate",
            serde_json::json!({"deletions": {"type": "array"}, "entities": {"type": "array"}}),
        );
        let add = |w: &mut mcap::Writer<BufWriter<File>>,
                   name: &str,
                   data: &[u8],
                   topic: &str|
         -> Result<u16> {
            let sid = w
                .add_schema(name, "jsonschema", data)
                .map_err(|e| mcap_err(&tmp, e))?;
            w.add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(|e| mcap_err(&tmp, e))
        };
        let channels = Channels {
            wearer_pc: add(
                &mut w,
                SCHEMA_POSE,
                &pose_schema,
                topics::WEARER_PERSON_CENTRIC,
            )?,
            wearer: add(&mut w, SCHEMA_POSE, &pose_schema, topics::WEARER_RELEASED)?,
            interactee: add(
                &mut w,
                SCHEMA_POSE,
                &pose_schema,
                topics::INTERACTEE_RELEASED,
            )?,
            keypoints: add(
                &mut w,
                SCHEMA_KEYPOINTS,
                &kp_schema,
                topics::INTERACTEE_KEYPOINTS,
            )?,
            homography: add(&mut w, SCHEMA_HOMOGRAPHY, &h_schema, topics::HOMOGRAPHY)?,
            scene_feature: add(
                &mut w,
                SCHEMA_SCENE_FEATURE,
                &s_schema,
                topics::SCENE_FEATURE,
            )?,
            image: add(
                &mut w,
                "foxglove.CompressedImage",
                &img_schema,
                topics::IMAGE,
            )?,
            scene: add(&mut w, "foxglove.SceneUpdate", &scene_schema, topics::SCENE)?,
        };
        Ok(SequenceWriter {
            writer: Some(w),
            channels,
            capture,
            fps,
            tmp,
            target: target.to_path_buf(),
            sequence: 0,
        })
    }

    fn put(&mut self, channel: u16, frame: u32, value: &impl Serialize) -> Result<()> {
        let data = serde_json::to_vec(value).map_err(|e| CoreError::Json {
            path: self.tmp.clone(),
            source: e,
        })?;
        let t = frame_time_ns(frame, self.fps);
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t,
            publish_time: t,
        };
        let tmp = self.tmp.clone();
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| CoreError::format(&tmp, "writer already finished"))?;
        w.write_to_known_channel(&header, &data)
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// Write every channel of one frame. Frames must come in order 1, 2, ...
    pub fn write_frame(&mut self, rec: &FrameRecord<'_>) -> Result<()> {
        let set = self.capture.joint_set();
        let flat: Vec<f64> = rec
            .wearer_released
            .iter()
            .flat_map(|p| p.iter().copied())
            .collect();
        let released = PoseMsg {
            frame: rec.frame,
            joint_set: set,
            coordinates: "released".into(),
            positions: to_nullable(&flat),
            confidence: rec.wearer_confidence.map(|c| c.to_vec()),
            body_frame: None,
            body_id: rec.wearer_body_id,
        };
        self.put(self.channels.wearer, rec.frame, &released)?;
        let (pc_positions, body_frame) = match BodyFrame::of_pose(self.capture, rec.wearer_released)
        {
            Ok(bf) => {
                let pc: Vec<f64> = bf
                    .apply_pose(rec.wearer_released)
                    .iter()
                    .flat_map(|p| p.iter().copied())
                    .collect();
                (to_nullable(&pc), Some(bf))
            }
            Err(_) => (vec![None; flat.len()], None),
        };
        let pc_msg = PoseMsg {
            frame: rec.frame,
            joint_set: set,
            coordinates: "person_centric".into(),
            positions: pc_positions,
            confidence: rec.wearer_confidence.map(|c| c.to_vec()),
            body_frame,
            body_id: rec.wearer_body_id,
        };
        self.put(self.channels.wearer_pc, rec.frame, &pc_msg)?;
        if let Some(inter) = rec.interactee_released {
            let flat: Vec<f64> = inter.iter().flat_map(|p| p.iter().copied()).collect();
            let msg = PoseMsg {
                frame: rec.frame,
                joint_set: set,
                coordinates: "released".into(),
                positions: to_nullable(&flat),
                confidence: rec.interactee_confidence.map(|c| c.to_vec()),
                body_frame: None,
                body_id: rec.interactee_body_id,
            };
            self.put(self.channels.interactee, rec.frame, &msg)?;
        }
        self.put(self.channels.keypoints, rec.frame, rec.keypoints)?;
        self.put(self.channels.homography, rec.frame, rec.homography)?;
        if let Some((extractor, values)) = rec.scene {
            let msg = SceneFeatureMsg {
                frame: rec.frame,
                extractor: extractor.to_string(),
                values: values.to_vec(),
            };
            self.put(self.channels.scene_feature, rec.frame, &msg)?;
        }
        let t = frame_time_ns(rec.frame, self.fps);
        let stamp = serde_json::json!({"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000});
        if let Some(jpeg) = rec.jpeg {
            let img = serde_json::json!({
                "timestamp": stamp, "frame_id": "ego_camera",
                "data": base64::engine::general_purpose::STANDARD.encode(jpeg), "format": "jpeg"
            });
            self.put(self.channels.image, rec.frame, &img)?;
        }
        let scene = scene_update(self.capture, stamp, rec);
        self.put(self.channels.scene, rec.frame, &scene)?;
        Ok(())
    }

    /// Write the metadata record and the summary, then rename into place.
    pub fn finish(mut self, meta: &SequenceMeta) -> Result<()> {
        let tmp = self.tmp.clone();
        let mut w = self
            .writer
            .take()
            .ok_or_else(|| CoreError::format(&tmp, "writer already finished"))?;
        let mut map = BTreeMap::new();
        map.insert(
            "json".to_string(),
            serde_json::to_string(meta).map_err(|e| CoreError::Json {
                path: tmp.clone(),
                source: e,
            })?,
        );
        map.insert("sequence".into(), meta.sequence.clone());
        map.insert("capture".into(), meta.capture.name().into());
        map.insert("activity".into(), meta.activity.key().into());
        map.insert("frames".into(), meta.frames.to_string());
        map.insert("fps".into(), meta.fps.to_string());
        map.insert("tool_version".into(), meta.tool_version.clone());
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata: map,
        })
        .map_err(|e| mcap_err(&tmp, e))?;
        w.finish().map_err(|e| mcap_err(&tmp, e))?;
        let buf = w.into_inner();
        let file = buf
            .into_inner()
            .map_err(|e| CoreError::io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| CoreError::io(&tmp, e))?;
        drop(file);
        crate::atomic::commit(&tmp, &self.target)
    }
}

impl Drop for SequenceWriter {
    fn drop(&mut self) {
        // An unfinished writer leaves nothing behind.
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Both skeletons as a `foxglove.SceneUpdate`: line lists of bones, the wearer in its
/// person-centric frame scaled to metres (1 shoulder width = 0.35 m), the interactee in the
/// same released coordinates transformed by the wearer's frame.
fn scene_update(
    capture: Capture,
    stamp: serde_json::Value,
    rec: &FrameRecord<'_>,
) -> serde_json::Value {
    const METRES_PER_SHOULDER: f64 = 0.35;
    let set = capture.joint_set();
    let Ok(bf) = BodyFrame::of_pose(capture, rec.wearer_released) else {
        return serde_json::json!({"deletions": [], "entities": []});
    };
    let lines = |pose: &[[f64; 3]], rgb: [f64; 3]| -> serde_json::Value {
        let mut points = Vec::new();
        for &(a, b) in set.bones() {
            let (pa, pb) = (bf.apply(pose[a]), bf.apply(pose[b]));
            if pa.iter().chain(pb.iter()).all(|v| v.is_finite()) {
                for p in [pa, pb] {
                    points.push(serde_json::json!({
                        "x": p[0] * METRES_PER_SHOULDER, "y": p[1] * METRES_PER_SHOULDER, "z": p[2] * METRES_PER_SHOULDER
                    }));
                }
            }
        }
        serde_json::json!({
            "type": 2, "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
            "thickness": 0.02, "scale_invariant": false, "points": points,
            "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 1.0}, "colors": [], "indices": []
        })
    };
    let entity = |id: &str, line: serde_json::Value| {
        serde_json::json!({
            "timestamp": stamp, "frame_id": "wearer", "id": id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false, "metadata": [],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [line],
            "triangles": [], "texts": [], "models": []
        })
    };
    let mut entities = vec![entity(
        "wearer",
        lines(rec.wearer_released, [0.1, 0.5, 1.0]),
    )];
    // Kinect interactees are normalised separately (their placement is not comparable), so
    // only Panoptic interactees, which share the world frame, are drawn.
    if let (Capture::Panoptic, Some(inter)) = (capture, rec.interactee_released) {
        entities.push(entity("interactee", lines(inter, [1.0, 0.4, 0.1])));
    }
    serde_json::json!({"deletions": [], "entities": entities})
}

/// Per-frame keypoints and features of a loaded sequence.
#[derive(Debug, Clone)]
pub struct SequenceData {
    pub meta: SequenceMeta,
    /// Wearer as released (NaN where the file had no number).
    pub wearer_released: Vec<Pose>,
    /// Per-joint confidence (Panoptic only).
    pub wearer_confidence: Option<Vec<Vec<f64>>>,
    /// Wearer in the person-centric frame; NaN where the frame was undefined.
    pub wearer_pc: Vec<Pose>,
    pub body_frames: Vec<Option<BodyFrame>>,
    pub interactee_released: Option<Vec<Pose>>,
    pub keypoints: Vec<KeypointsMsg>,
    pub homography: Vec<Vec<f64>>,
    pub scene: Option<Vec<Vec<f32>>>,
    /// Index (0-based) of this value's first frame in its sequence: 0 for a whole sequence,
    /// the block's start for a block of [`stream_sequence`].
    pub first_frame: usize,
}

impl SequenceData {
    pub fn frames(&self) -> usize {
        self.wearer_pc.len()
    }
    pub fn joint_set(&self) -> JointSet {
        self.meta.capture.joint_set()
    }

    /// Frames `start..end` (clamped) of this value as a block of its own, `first_frame` set
    /// accordingly: what [`stream_sequence`] would have given for that range.
    pub fn frames_range(&self, start: usize, end: usize) -> SequenceData {
        let end = end.min(self.frames());
        let start = start.min(end);
        SequenceData {
            meta: self.meta.clone(),
            wearer_released: self.wearer_released[start..end].to_vec(),
            wearer_confidence: self
                .wearer_confidence
                .as_ref()
                .map(|c| c[start..end].to_vec()),
            wearer_pc: self.wearer_pc[start..end].to_vec(),
            body_frames: self
                .body_frames
                .get(start..end)
                .map(<[_]>::to_vec)
                .unwrap_or_default(),
            interactee_released: self
                .interactee_released
                .as_ref()
                .map(|v| v[start..end].to_vec()),
            keypoints: self.keypoints[start..end].to_vec(),
            homography: self.homography[start..end].to_vec(),
            scene: self.scene.as_ref().map(|v| v[start..end].to_vec()),
            first_frame: self.first_frame + start,
        }
    }
}

/// Read the metadata record only.
pub fn read_meta(path: &Path) -> Result<SequenceMeta> {
    guarded(path, || meta_of_file(path))
}

/// The `json` entry of a `you2me.sequence` Metadata record body (None for another name),
/// parsed by hand with every length bounds-checked (the `mcap` crate's summary parser
/// allocates whatever a corrupt string length claims).
fn metadata_json(path: &Path, at: u64, rec: &[u8]) -> Result<Option<String>> {
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: m,
    };
    struct Cursor<'a> {
        b: &'a [u8],
        i: usize,
    }
    impl<'a> Cursor<'a> {
        fn u32(&mut self) -> Option<u32> {
            let v = self.b.get(self.i..self.i + 4)?;
            self.i += 4;
            Some(u32::from_le_bytes(v.try_into().ok()?))
        }
        fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
            let v = self.b.get(self.i..self.i.checked_add(n)?)?;
            self.i += n;
            Some(v)
        }
        fn string(&mut self) -> Option<&'a str> {
            let n = self.u32()? as usize;
            std::str::from_utf8(self.bytes(n)?).ok()
        }
    }
    let mut c = Cursor { b: rec, i: 0 };
    let err = || bad(format!("corrupt metadata record at byte {at}"));
    let name = c.string().ok_or_else(err)?;
    if name != METADATA_NAME {
        return Ok(None);
    }
    let map_len = c.u32().ok_or_else(err)? as usize;
    let map = c.bytes(map_len).ok_or_else(err)?;
    let mut m = Cursor { b: map, i: 0 };
    while m.i < map.len() {
        let k = m.string().ok_or_else(err)?;
        let v = m.string().ok_or_else(err)?;
        if k == "json" {
            return Ok(Some(v.to_string()));
        }
    }
    Err(CoreError::format(
        path,
        "sequence metadata has no `json` entry",
    ))
}

/// The sequence metadata, found by walking the top-level records and reading only the
/// Metadata ones (every other record is skipped with a seek).
fn meta_of_file(path: &Path) -> Result<SequenceMeta> {
    let mut json = None;
    walk_records(
        path,
        u64::MAX,
        |op| op == 0x0C,
        |at, _op, body| {
            json = metadata_json(path, at, body)?;
            Ok(json.is_none())
        },
    )?;
    let json = json.ok_or_else(|| {
        CoreError::format(
            path,
            format!("no `{METADATA_NAME}` metadata record: not written by you2me-bench ingest"),
        )
    })?;
    serde_json::from_str(&json).map_err(|e| CoreError::Json {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Walk the top-level records of an MCAP file from disk, one record in memory at a time:
/// `want(op)` says which record bodies to read (the others are skipped with a seek) and
/// `f(byte offset, op, body)` returns whether to go on. Stops after the footer. Every length
/// is checked against the file size, and no body larger than [`MAX_CHUNK_BYTES`] is read.
fn walk_records(
    path: &Path,
    max_file_bytes: u64,
    mut want: impl FnMut(u8) -> bool,
    mut f: impl FnMut(u64, u8, &[u8]) -> Result<bool>,
) -> Result<()> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e| CoreError::io(path, e);
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: m,
    };
    let file = File::open(path).map_err(io)?;
    let size = file.metadata().map_err(io)?.len();
    if size > max_file_bytes {
        return Err(bad(format!(
            "{size} bytes: larger than the limit of {max_file_bytes}"
        )));
    }
    let mut r = std::io::BufReader::with_capacity(1 << 16, file);
    const MAGIC: u64 = 8;
    if size < MAGIC {
        return Err(bad("shorter than the MCAP magic".into()));
    }
    r.seek(SeekFrom::Start(MAGIC)).map_err(io)?;
    let mut at = MAGIC;
    let mut body = Vec::new();
    while at + 9 <= size {
        let mut head = [0u8; 9];
        r.read_exact(&mut head).map_err(io)?;
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        if len > size - at - 9 {
            return Err(bad(format!(
                "record at byte {at} runs past the end of the file"
            )));
        }
        if want(op) {
            if len > MAX_CHUNK_BYTES {
                return Err(bad(format!(
                    "record at byte {at} claims {len} bytes (limit {MAX_CHUNK_BYTES})"
                )));
            }
            body.resize(len as usize, 0);
            r.read_exact(&mut body).map_err(io)?;
            if !f(at, op, &body)? {
                return Ok(());
            }
        } else {
            r.seek_relative(len as i64).map_err(io)?;
        }
        if op == 0x02 {
            break; // footer
        }
        at += 9 + len;
    }
    Ok(())
}

/// What [`stream_messages`] calls per message: (topic, schema name, log time, data) -> go on?
type MessageVisitor<'a> = dyn FnMut(&str, &str, u64, &[u8]) -> Result<bool> + 'a;

/// Call `f(topic, schema name, log time ns, payload)` for every message of an MCAP file in
/// file order, reading one chunk at a time (memory does not grow with the file), with each
/// record's length-prefixed fields checked before the `mcap` crate parses it. `f` sees the
/// messages on the topics `keep` accepts (the others are not copied) and returns whether to
/// go on.
fn stream_messages(
    path: &Path,
    max_file_bytes: u64,
    keep: &dyn Fn(&str) -> bool,
    f: &mut MessageVisitor<'_>,
) -> Result<()> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // channel id -> (topic, schema id)
    let mut channels: BTreeMap<u16, (String, u16)> = BTreeMap::new();
    let mut on_record = |at: u64, op: u8, body: &[u8]| -> Result<bool> {
        check_fields(path, at as usize, op, body)?;
        match op {
            0x03..=0x05 => {}
            _ => return Ok(true),
        }
        match mcap::parse_record(op, body).map_err(|e| mcap_err(path, e))? {
            mcap::records::Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            mcap::records::Record::Channel(c) => {
                channels.insert(c.id, (c.topic, c.schema_id));
            }
            mcap::records::Record::Message { header, data } => {
                let (topic, schema_id) =
                    channels
                        .get(&header.channel_id)
                        .ok_or_else(|| CoreError::Mcap {
                            path: path.to_path_buf(),
                            message: format!(
                                "message at byte {at} on unknown channel {}",
                                header.channel_id
                            ),
                        })?;
                if keep(topic) {
                    let schema = schemas.get(schema_id).map(String::as_str).unwrap_or("");
                    return f(topic, schema, header.log_time, &data);
                }
            }
            _ => {}
        }
        Ok(true)
    };
    let mut go_on = true;
    // Besides schemas, channels, messages and chunks, the small records whose strings and maps
    // a corrupt file could overrun (indexes, statistics, metadata) are read and checked, so a
    // damaged file is refused as a whole as before; message indexes and attachments are skipped.
    let read = |op: u8| {
        matches!(
            op,
            0x03 | 0x04 | 0x05 | 0x06 | 0x08 | 0x0A | 0x0B | 0x0C | 0x0D
        )
    };
    walk_records(path, max_file_bytes, read, |at, op, body| {
        if op == 0x06 {
            let data = chunk_records(path, at as usize, body)?;
            let mut i = 0usize;
            while i < data.len() && go_on {
                let inner_op = data[i];
                let len =
                    u64::from_le_bytes(data[i + 1..i + 9].try_into().unwrap_or([0; 8])) as usize;
                go_on = on_record(at, inner_op, &data[i + 9..i + 9 + len])?;
                i += 9 + len;
            }
        } else {
            go_on = on_record(at, op, body)?;
        }
        Ok(go_on)
    })
}

/// Largest uncompressed chunk accepted (ingest writes chunks of about 1 MB).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

thread_local! {
    static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// True while a [`guarded`] parse runs on this thread: a panic hook can stay silent, since the
/// panic becomes an ordinary error.
pub fn in_guarded_parse() -> bool {
    GUARDED.with(|g| g.get())
}

/// Run a parse of untrusted bytes through the `mcap` crate, turning a panic inside it (the
/// fuzzer found `capacity overflow` on corrupt chunks) into an error naming the file.
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let was = GUARDED.with(|g| g.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(was));
    r.unwrap_or_else(|_| {
        Err(CoreError::Mcap {
            path: path.to_path_buf(),
            message: "corrupt records (reader panicked)".into(),
        })
    })
}

/// The metadata's frame count, refused when the file is too small to hold that many frames
/// (each frame's messages take at least a byte even compressed), so that a corrupt count
/// cannot make the reader allocate per-frame slots for billions of frames.
fn frames_within_file(path: &Path, meta: &SequenceMeta) -> Result<usize> {
    let size = std::fs::metadata(path)
        .map_err(|e| CoreError::io(path, e))?
        .len();
    if meta.frames as u64 > size {
        return Err(CoreError::format(
            path,
            format!(
                "metadata claims {} frames, more than a {size}-byte file can hold",
                meta.frames
            ),
        ));
    }
    Ok(meta.frames as usize)
}

/// Field layouts of the MCAP records that carry length-prefixed strings, maps or bytes.
#[derive(Clone, Copy)]
enum Field {
    Fixed(usize),
    /// u32 length + UTF-8 bytes
    Str,
    /// u32 length + bytes (maps of fixed-size entries, schema data)
    Bytes32,
    /// u32 byte length + (string, string) pairs
    StrMap,
}

/// Check that every length-prefixed field of a record fits inside the record, before the
/// `mcap` crate's parser allocates what the prefix claims (the fuzzer found 4 GB requests).
fn check_fields(path: &Path, at: usize, op: u8, body: &[u8]) -> Result<()> {
    use Field::*;
    let layout: &[Field] = match op {
        0x03 => &[Fixed(2), Str, Str, Bytes32], // Schema
        0x04 => &[Fixed(4), Str, Str, StrMap],  // Channel
        0x08 => &[Fixed(32), Bytes32, Fixed(8), Str, Fixed(16)], // ChunkIndex
        0x0A => &[Fixed(40), Str, Str],         // AttachmentIndex
        0x0B => &[Fixed(8 + 2 + 4 * 4 + 16), Bytes32], // Statistics
        0x0C => &[Str, StrMap],                 // Metadata
        0x0D => &[Fixed(16), Str],              // MetadataIndex
        _ => return Ok(()),
    };
    let bad = || CoreError::Mcap {
        path: path.to_path_buf(),
        message: format!("record {op:#04x} at byte {at}: a length runs past the record"),
    };
    let take_len = |i: &mut usize| -> Result<usize> {
        let b = body.get(*i..*i + 4).ok_or_else(bad)?;
        *i += 4;
        let n = u32::from_le_bytes(b.try_into().map_err(|_| bad())?) as usize;
        if n > body.len() - *i {
            return Err(bad());
        }
        Ok(n)
    };
    let mut i = 0usize;
    for f in layout {
        match *f {
            Fixed(n) => {
                if n > body.len() - i {
                    return Err(bad());
                }
                i += n;
            }
            Str | Bytes32 => i += take_len(&mut i)?,
            StrMap => {
                let n = take_len(&mut i)?;
                let end = i + n;
                while i < end {
                    for _ in 0..2 {
                        let k = take_len(&mut i)?;
                        if i + k > end {
                            return Err(bad());
                        }
                        i += k;
                    }
                }
            }
        }
    }
    Ok(())
}

/// The records of a chunk, decompressed, after checking its declared sizes and that every
/// record inside fits in the decompressed data (the `mcap` reader allocates whatever an inner
/// record claims): every inner record's 9-byte header and body lie inside the returned bytes.
fn chunk_records<'a>(path: &Path, at: usize, body: &'a [u8]) -> Result<std::borrow::Cow<'a, [u8]>> {
    let bad = |m: String| CoreError::Mcap {
        path: path.to_path_buf(),
        message: format!("chunk at byte {at}: {m}"),
    };
    let u64_at = |o: usize| {
        body.get(o..o + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    };
    let uncompressed = u64_at(16).ok_or_else(|| bad("truncated header".into()))?;
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(bad(format!(
            "claims {uncompressed} uncompressed bytes (limit {MAX_CHUNK_BYTES})"
        )));
    }
    let clen = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as usize)
        .ok_or_else(|| bad("truncated header".into()))?;
    let comp_end = 32usize
        .checked_add(clen)
        .filter(|&e| e <= body.len())
        .ok_or_else(|| bad("bad compression name".into()))?;
    let compression =
        std::str::from_utf8(&body[32..comp_end]).map_err(|_| bad("bad compression name".into()))?;
    let rlen = u64_at(comp_end).ok_or_else(|| bad("truncated header".into()))?;
    let records = body
        .get(comp_end + 8..)
        .filter(|r| r.len() as u64 >= rlen)
        .ok_or_else(|| bad("records run past the chunk".into()))?;
    let records = &records[..rlen as usize];
    let data: std::borrow::Cow<'a, [u8]> = match compression {
        "" => std::borrow::Cow::Borrowed(records),
        "zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, uncompressed as usize)
                .map_err(|e| bad(format!("zstd: {e}")))?,
        ),
        other => return Err(bad(format!("unsupported chunk compression {other:?}"))),
    };
    if data.len() as u64 != uncompressed {
        return Err(bad(format!(
            "decompresses to {} bytes, header says {uncompressed}",
            data.len()
        )));
    }
    let mut i = 0usize;
    while i < data.len() {
        let len = data
            .get(i + 1..i + 9)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
            .ok_or_else(|| bad("truncated inner record".into()))?;
        if len > (data.len() - i - 9) as u64 {
            return Err(bad(format!(
                "inner record at offset {i} claims {len} bytes"
            )));
        }
        i += 9 + len as usize;
    }
    Ok(data)
}

/// Largest outside MCAP file (e.g. a ROS 2 bag) read by [`for_each_mcap_message`].
pub const MAX_OUTSIDE_MCAP_BYTES: u64 = 16 << 30;

/// Call `f(topic, schema name, log time ns, payload)` for every message of an MCAP file from
/// outside (e.g. a ROS 2 bag in MCAP storage), in file order, with the same record checks and
/// panic guard as [`load_sequence`]. Chunks compressed with anything but zstd or nothing are
/// refused by the reader with an error naming the file.
pub fn for_each_mcap_message<E: From<CoreError>>(
    path: &Path,
    mut f: impl FnMut(&str, &str, u64, &[u8]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        stream_messages(
            path,
            MAX_OUTSIDE_MCAP_BYTES,
            &|_| true,
            &mut |topic, schema, log_ns, data| caller.keep(f(topic, schema, log_ns, data)),
        )
    });
    caller.finish(walked)
}

/// The caller's own error from inside a reader's callback: kept while the reader stops
/// cleanly (the callback returns "stop"), and returned after the reader's errors, unchanged.
struct CallerError<E>(Option<E>);

impl<E: From<CoreError>> CallerError<E> {
    fn new() -> Self {
        CallerError(None)
    }

    /// What a reader's callback returns: go on after `Ok`; keep the error and stop after `Err`.
    fn keep(&mut self, r: std::result::Result<(), E>) -> Result<bool> {
        match r {
            Ok(()) => Ok(true),
            Err(e) => {
                self.0 = Some(e);
                Ok(false)
            }
        }
    }

    fn failed(&self) -> bool {
        self.0.is_some()
    }

    /// The reader's error if it failed, else the caller's, if any.
    fn finish(self, walked: Result<()>) -> std::result::Result<(), E> {
        walked?;
        self.0.map_or(Ok(()), Err)
    }
}

/// Load a sequence (everything but the images), streaming: memory holds the per-frame
/// values and one chunk of the file, whatever the file's size (images are skipped unread).
pub fn load_sequence(path: &Path) -> Result<SequenceData> {
    let mut whole = None;
    guarded(path, || {
        read_blocks(path, usize::MAX, &mut |block| {
            whole = Some(block);
            Ok(true)
        })
    })?;
    // A sequence of 0 frames still yields its one (empty) block.
    whole.ok_or_else(|| CoreError::format(path, "no frames block (internal)"))
}

/// Frames per block of [`stream_sequence`] unless the caller asks otherwise: about 4 MB of
/// values for a Kinect sequence (the peak memory of `eval` grows with it, up to this length).
pub const DEFAULT_BLOCK_FRAMES: usize = 1024;

/// Read a sequence block by block: `f` gets frames `first_frame .. first_frame + frames()` as
/// a [`SequenceData`] of at most `block_frames` frames, in order, so that memory holds one
/// block (plus one chunk of the file) however long the sequence is. A sequence of 0 frames
/// gives one empty block. The file's messages must come in frame order, as
/// [`SequenceWriter`] writes them; a message of a frame before the current block is an error
/// naming both frames. Errors from `f` are returned as they are, with the same record checks
/// and panic guard as [`load_sequence`].
pub fn stream_sequence<E: From<CoreError>>(
    path: &Path,
    block_frames: usize,
    mut f: impl FnMut(SequenceData) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        read_blocks(path, block_frames.max(1), &mut |block| {
            caller.keep(f(block))
        })
    });
    caller.finish(walked)
}

/// Call `f(frame index (0-based), released wearer pose, its confidence)` for every frame of a
/// sequence, reading only the released wearer topic: the cheap first pass of a streaming
/// evaluation, which needs sequence-wide statistics (median shoulder widths) before it
/// scores the first frame. Frames must come in order, each once.
pub fn stream_wearer_released<E: From<CoreError>>(
    path: &Path,
    mut f: impl FnMut(usize, &Pose, Option<&[f64]>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        let meta = meta_of_file(path)?;
        let n = frames_within_file(path, &meta)?;
        let set = meta.capture.joint_set();
        let mut next = 0usize;
        stream_messages(
            path,
            u64::MAX,
            &|t| t == topics::WEARER_RELEASED,
            &mut |_topic, _schema, _log_ns, data| {
                let p: PoseMsg = serde_json::from_slice(data).map_err(|e| CoreError::Json {
                    path: path.to_path_buf(),
                    source: e,
                })?;
                if p.frame as usize != next + 1 {
                    return Err(CoreError::format(
                    path,
                    format!("frame {}: released wearer pose where frame {} was due (the file is not in frame order)", p.frame, next + 1),
                ));
                }
                let pose = pose_of(path, set, &p)?;
                next += 1;
                caller.keep(f(next - 1, &pose, p.confidence.as_deref()))
            },
        )?;
        if !caller.failed() && next != n {
            return Err(CoreError::format(
                path,
                format!("frame {}: no released wearer pose message", next + 1),
            ));
        }
        Ok(())
    });
    caller.finish(walked)
}

/// The pose of a `you2me.Pose3D` message, its value count checked against the joint set.
fn pose_of(path: &Path, set: JointSet, p: &PoseMsg) -> Result<Pose> {
    let bad = |what: &str| CoreError::format(path, format!("frame {}: {what}", p.frame));
    if p.positions.len() != 3 * set.len() {
        return Err(bad("pose has the wrong number of values"));
    }
    unflatten(&from_nullable(&p.positions)).ok_or_else(|| bad("bad pose"))
}

/// The per-frame slots of frames `start .. start + len` while their messages arrive.
struct BlockSlots {
    start: usize,
    wearer_released: Vec<Option<Pose>>,
    wearer_conf: Vec<Option<Vec<f64>>>,
    wearer_pc: Vec<Option<Pose>>,
    body_frames: Vec<Option<BodyFrame>>,
    interactee: Vec<Option<Pose>>,
    keypoints: Vec<Option<KeypointsMsg>>,
    homography: Vec<Option<Vec<f64>>>,
    scene: Vec<Option<Vec<f32>>>,
}

impl BlockSlots {
    fn new(start: usize, len: usize) -> Self {
        BlockSlots {
            start,
            wearer_released: vec![None; len],
            wearer_conf: vec![None; len],
            wearer_pc: vec![None; len],
            body_frames: vec![None; len],
            interactee: vec![None; len],
            keypoints: vec![None; len],
            homography: vec![None; len],
            scene: vec![None; len],
        }
    }

    fn len(&self) -> usize {
        self.wearer_pc.len()
    }

    /// The finished block, or an error naming the first frame (1-based) that lacks a message;
    /// `later` is the frame whose message closed the block early, if one did.
    fn into_block(
        self,
        path: &Path,
        meta: &SequenceMeta,
        later: Option<u32>,
    ) -> Result<SequenceData> {
        let start = self.start;
        fn all<T>(
            path: &Path,
            start: usize,
            v: Vec<Option<T>>,
            what: &str,
            later: Option<u32>,
        ) -> Result<Vec<T>> {
            let mut out = Vec::with_capacity(v.len());
            for (i, x) in v.into_iter().enumerate() {
                out.push(x.ok_or_else(|| {
                    let frame = start + i + 1;
                    CoreError::format(path, match later {
                        Some(l) => format!("frame {frame}: no {what} message before one of frame {l} (the file is not in frame order, or lacks it)"),
                        None => format!("frame {frame}: no {what} message"),
                    })
                })?);
            }
            Ok(out)
        }
        let n = self.len();
        let has_conf = n > 0 && self.wearer_conf.iter().all(|c| c.is_some());
        let interactee_released = if meta.has_interactee_3d {
            Some(all(path, start, self.interactee, "interactee pose", later)?)
        } else {
            None
        };
        let scene = if meta.scene_extractor.is_some() {
            Some(all(path, start, self.scene, "scene feature", later)?)
        } else {
            None
        };
        Ok(SequenceData {
            wearer_released: all(
                path,
                start,
                self.wearer_released,
                "released wearer pose",
                later,
            )?,
            wearer_confidence: if has_conf {
                Some(self.wearer_conf.into_iter().flatten().collect())
            } else {
                None
            },
            wearer_pc: all(
                path,
                start,
                self.wearer_pc,
                "person-centric wearer pose",
                later,
            )?,
            body_frames: self.body_frames,
            interactee_released,
            keypoints: all(path, start, self.keypoints, "keypoints", later)?,
            homography: all(path, start, self.homography, "homography", later)?,
            scene,
            first_frame: start,
            meta: meta.clone(),
        })
    }
}

/// The reader behind [`load_sequence`] and [`stream_sequence`]; `f` returns whether to go on.
fn read_blocks(
    path: &Path,
    block_frames: usize,
    f: &mut dyn FnMut(SequenceData) -> Result<bool>,
) -> Result<()> {
    let meta = meta_of_file(path)?;
    let n = frames_within_file(path, &meta)?;
    let set = meta.capture.joint_set();
    let bad = |frame: u32, what: &str| CoreError::format(path, format!("frame {frame}: {what}"));
    let block_len = |start: usize| block_frames.min(n - start);
    let mut slots = BlockSlots::new(0, block_len(0));
    let mut stopped = false;
    let wanted = |t: &str| {
        matches!(
            t,
            topics::WEARER_RELEASED
                | topics::WEARER_PERSON_CENTRIC
                | topics::INTERACTEE_RELEASED
                | topics::INTERACTEE_KEYPOINTS
                | topics::HOMOGRAPHY
                | topics::SCENE_FEATURE
        )
    };
    stream_messages(
        path,
        u64::MAX,
        &wanted,
        &mut |topic, _schema, _log_ns, data| {
            let json_err = |e| CoreError::Json {
                path: path.to_path_buf(),
                source: e,
            };
            // Every message names its frame; find (and, moving forward, open) its block.
            let mut slot = |frame: u32| -> Result<Option<usize>> {
                if frame == 0 || frame as usize > n {
                    return Err(bad(frame, "frame number outside 1..=frames"));
                }
                let i = frame as usize - 1;
                if i < slots.start {
                    return Err(bad(
                    frame,
                    &format!("message after one of frame {}: the file is not in frame order (re-ingest it)", slots.start + 1),
                ));
                }
                while i >= slots.start + slots.len() {
                    let next = slots.start + slots.len();
                    let done =
                        std::mem::replace(&mut slots, BlockSlots::new(next, block_len(next)));
                    if !f(done.into_block(path, &meta, Some(frame))?)? {
                        stopped = true;
                        return Ok(None);
                    }
                }
                Ok(Some(i - slots.start))
            };
            match topic {
                topics::WEARER_RELEASED
                | topics::WEARER_PERSON_CENTRIC
                | topics::INTERACTEE_RELEASED => {
                    let p: PoseMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(p.frame)? else {
                        return Ok(false);
                    };
                    let pose = pose_of(path, set, &p)?;
                    match topic {
                        topics::WEARER_RELEASED => {
                            slots.wearer_released[i] = Some(pose);
                            slots.wearer_conf[i] = p.confidence;
                        }
                        topics::WEARER_PERSON_CENTRIC => {
                            slots.wearer_pc[i] = Some(pose);
                            slots.body_frames[i] = p.body_frame;
                        }
                        _ => slots.interactee[i] = Some(pose),
                    }
                }
                topics::INTERACTEE_KEYPOINTS => {
                    let k: KeypointsMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(k.frame)? else {
                        return Ok(false);
                    };
                    if k.keypoints.len() != 75 {
                        return Err(bad(k.frame, "keypoints must have 75 values"));
                    }
                    slots.keypoints[i] = Some(k);
                }
                topics::HOMOGRAPHY => {
                    let h: HomographyMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(h.frame)? else {
                        return Ok(false);
                    };
                    if h.values.len() != 135 {
                        return Err(bad(h.frame, "homography stack must have 135 values"));
                    }
                    slots.homography[i] = Some(h.values);
                }
                topics::SCENE_FEATURE => {
                    let s: SceneFeatureMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(s.frame)? else {
                        return Ok(false);
                    };
                    slots.scene[i] = Some(s.values);
                }
                _ => {}
            }
            Ok(true)
        },
    )?;
    if stopped {
        return Ok(());
    }
    // The last block, and any blocks after the last message (whose frames lack messages: the
    // first of them is reported).
    loop {
        let next = slots.start + slots.len();
        let last = next >= n;
        let done = std::mem::replace(
            &mut slots,
            BlockSlots::new(next, if last { 0 } else { block_len(next) }),
        );
        if !f(done.into_block(path, &meta, None)?)? || last {
            return Ok(());
        }
    }
}

/// One channel's line in an [`Inspection`].
#[derive(Debug, Clone, Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub schema: String,
    pub message_encoding: String,
    pub messages: u64,
}

/// What `inspect` prints.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    pub file: String,
    pub bytes: u64,
    pub messages: u64,
    pub chunks: usize,
    pub compression: Vec<String>,
    pub start_ns: u64,
    pub end_ns: u64,
    pub channels: Vec<ChannelSummary>,
    pub meta: SequenceMeta,
}

/// Summarise an ingested MCAP file from its summary section.
pub fn inspect(path: &Path) -> Result<Inspection> {
    guarded(path, || inspect_unguarded(path))
}

fn inspect_unguarded(path: &Path) -> Result<Inspection> {
    let meta = meta_of_file(path)?;
    // the loader's record checks, before the `mcap` crate's summary parser sees the bytes
    stream_messages(path, u64::MAX, &|_| false, &mut |_, _, _, _| Ok(true))?;
    let buf = std::fs::read(path).map_err(|e| CoreError::io(path, e))?;
    let summary = mcap::Summary::read(&buf)
        .map_err(|e| mcap_err(path, e))?
        .ok_or_else(|| CoreError::format(path, "MCAP has no summary section"))?;
    let stats = summary
        .stats
        .clone()
        .ok_or_else(|| CoreError::format(path, "MCAP has no statistics record"))?;
    let mut channels: Vec<ChannelSummary> = summary
        .channels
        .values()
        .map(|c| ChannelSummary {
            topic: c.topic.clone(),
            schema: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            messages: stats
                .channel_message_counts
                .get(&c.id)
                .copied()
                .unwrap_or(0),
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    let mut compression: Vec<String> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.clone())
        .collect();
    compression.sort();
    compression.dedup();
    Ok(Inspection {
        file: path.display().to_string(),
        bytes: buf.len() as u64,
        messages: stats.message_count,
        chunks: summary.chunk_indexes.len(),
        compression,
        start_ns: stats.message_start_time,
        end_ns: stats.message_end_time,
        channels,
        meta,
    })
}

/// The JPEG bytes of every frame (`/camera/image`), in frame order; an error when the file was
/// ingested with `--no-images` or a frame is missing.
pub fn load_images(path: &Path) -> Result<Vec<Vec<u8>>> {
    guarded(path, || load_images_unguarded(path))
}

fn load_images_unguarded(path: &Path) -> Result<Vec<Vec<u8>>> {
    let (meta, n) = image_meta(path)?;
    let mut out: Vec<Option<Vec<u8>>> = vec![None; n];
    stream_messages(
        path,
        u64::MAX,
        &|t| t == topics::IMAGE,
        &mut |_topic, _schema, _log_ns, data| {
            let (frame, bytes) = image_of(path, &meta, n, data)?;
            out[frame - 1] = Some(bytes);
            Ok(true)
        },
    )?;
    out.into_iter()
        .enumerate()
        .map(|(i, b)| {
            b.ok_or_else(|| CoreError::format(path, format!("frame {}: no image", i + 1)))
        })
        .collect()
}

/// The metadata and frame count of a file whose images are wanted.
fn image_meta(path: &Path) -> Result<(SequenceMeta, usize)> {
    let meta = meta_of_file(path)?;
    if !meta.has_images {
        return Err(CoreError::format(
            path,
            "ingested without images (--no-images); re-ingest to use the frames",
        ));
    }
    let n = frames_within_file(path, &meta)?;
    Ok((meta, n))
}

/// The frame number (1-based, from the image's time stamp) and JPEG bytes of an image message.
fn image_of(
    path: &Path,
    meta: &SequenceMeta,
    frames: usize,
    data: &[u8],
) -> Result<(usize, Vec<u8>)> {
    #[derive(Deserialize)]
    struct Img {
        timestamp: Stamp,
        data: String,
    }
    #[derive(Deserialize)]
    struct Stamp {
        sec: u64,
        nsec: u64,
    }
    let img: Img = serde_json::from_slice(data).map_err(|e| CoreError::Json {
        path: path.to_path_buf(),
        source: e,
    })?;
    let t = img.timestamp.sec as f64 + img.timestamp.nsec as f64 * 1e-9;
    let frame = (t * meta.fps).round() as usize + 1;
    if frame == 0 || frame > frames {
        return Err(CoreError::format(
            path,
            format!("image at {t} s is outside the sequence"),
        ));
    }
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(img.data.as_bytes())
        .map_err(|e| CoreError::format(path, format!("frame {frame}: bad base64 image: {e}")))?;
    Ok((frame, bytes))
}

/// The JPEG bytes of a sequence's frames (`/camera/image`) one at a time, in frame order, for
/// a method that takes a long sequence's frames as it predicts: a reader thread walks the
/// file and stays at most [`ImageStream::AHEAD`] frames ahead, so memory holds those frames,
/// not the sequence. The file's images must come in frame order, as [`SequenceWriter`]
/// writes them. Dropping the stream stops the thread.
pub struct ImageStream {
    path: PathBuf,
    next: usize,
    frames: usize,
    images: Option<std::sync::mpsc::Receiver<Result<Vec<u8>>>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl ImageStream {
    /// Frames the reader thread may hold ahead of the consumer.
    pub const AHEAD: usize = 32;

    pub fn open(path: &Path) -> Result<ImageStream> {
        let (meta, n) = image_meta(path)?;
        let (send, images) = std::sync::mpsc::sync_channel(Self::AHEAD);
        let file = path.to_path_buf();
        let reader = std::thread::Builder::new()
            .name("image-stream".into())
            .spawn(move || {
                let walked = guarded(&file, || {
                    let mut next = 1usize;
                    stream_messages(&file, u64::MAX, &|t| t == topics::IMAGE, &mut |_topic, _schema, _log_ns, data| {
                        let (frame, bytes) = image_of(&file, &meta, n, data)?;
                        if frame != next {
                            return Err(CoreError::format(
                                &file,
                                format!("frame {frame}: image where the one of frame {next} was due (the file is not in frame order; re-ingest it)"),
                            ));
                        }
                        next += 1;
                        // a send fails once the consumer has dropped the stream: stop reading
                        Ok(send.send(Ok(bytes)).is_ok())
                    })
                });
                if let Err(e) = walked {
                    let _ = send.send(Err(e));
                }
            })
            .map_err(|e| CoreError::io(path, e))?;
        Ok(ImageStream {
            path: path.to_path_buf(),
            next: 0,
            frames: n,
            images: Some(images),
            reader: Some(reader),
        })
    }

    /// The JPEG bytes of the next frame.
    pub fn next_frame(&mut self) -> Result<Vec<u8>> {
        let frame = self.next + 1;
        if frame > self.frames {
            return Err(CoreError::format(
                &self.path,
                format!("frame {frame}: past the sequence's {} frames", self.frames),
            ));
        }
        match self.images.as_ref().and_then(|rx| rx.recv().ok()) {
            Some(Ok(bytes)) => {
                self.next += 1;
                Ok(bytes)
            }
            Some(Err(e)) => {
                self.images = None;
                Err(e)
            }
            None => Err(CoreError::format(
                &self.path,
                format!("frame {frame}: no image"),
            )),
        }
    }
}

impl Drop for ImageStream {
    fn drop(&mut self) {
        drop(self.images.take());
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

#[cfg(test)]
mod fuzz_regressions {
    /// Inputs the fuzzer (tests/fuzz) found to abort or panic the reader; each must now be a
    /// clean error.
    #[test]
    fn fuzzer_findings_are_errors() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fuzz/artifacts/mcap_sequence");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            assert!(super::load_sequence(&p).is_err(), "{}", p.display());
            let _ = super::inspect(&p);
            n += 1;
        }
        assert!(n >= 3, "artifacts missing in {}", dir.display());
    }
}

#[cfg(test)]
mod block_tests {
    use super::*;

    /// A Panoptic sequence of `n` frames with interactee poses and scene features.
    fn write_sequence(path: &Path, n: u32) -> SequenceMeta {
        write_frames(path, n, &(1..=n).collect::<Vec<u32>>())
    }

    /// The same, its frames written in the order given.
    fn write_frames(path: &Path, n: u32, order: &[u32]) -> SequenceMeta {
        let capture = Capture::Panoptic;
        let j = capture.joint_set().len();
        let mut w = SequenceWriter::create(path, capture, 30.0).unwrap();
        for &f in order {
            let pose: Vec<[f64; 3]> = (0..j)
                .map(|k| {
                    [
                        k as f64 + f as f64 * 0.01,
                        -(k as f64),
                        0.5 * k as f64 + 1.0,
                    ]
                })
                .collect();
            let inter: Vec<[f64; 3]> = pose.iter().map(|p| [p[0] + 100.0, p[1], p[2]]).collect();
            let conf: Vec<f64> = (0..j)
                .map(|k| {
                    if (k + f as usize).is_multiple_of(5) {
                        -1.0
                    } else {
                        0.9
                    }
                })
                .collect();
            let kp = KeypointsMsg {
                frame: f,
                image_width: 640,
                image_height: 480,
                people: Some(1),
                chosen: Some(0),
                keypoints: vec![f as f64; 75],
            };
            let h = HomographyMsg {
                frame: f,
                source: "shipped".into(),
                values: vec![f as f64 * 0.5; 135],
            };
            let scene = vec![f as f32; 4];
            w.write_frame(&FrameRecord {
                frame: f,
                wearer_released: &pose,
                wearer_confidence: Some(&conf),
                wearer_body_id: Some(1),
                interactee_released: Some(&inter),
                interactee_confidence: None,
                interactee_body_id: Some(2),
                keypoints: &kp,
                homography: &h,
                scene: Some(("test", &scene)),
                jpeg: None,
            })
            .unwrap();
        }
        let meta = SequenceMeta {
            sequence: "11-hand1".into(),
            capture,
            activity: Activity::HandGames,
            frames: n,
            fps: 30.0,
            image_width: 640,
            image_height: 480,
            has_interactee_3d: true,
            has_images: false,
            homography_layout: "test".into(),
            scene_extractor: Some("test".into()),
            scene_dim: Some(4),
            openpose_scale: "pixels".into(),
            wearer: None,
            source_hashes: BTreeMap::new(),
            warnings: Vec::new(),
            tool_version: "test".into(),
            sync: None,
        };
        w.finish(&meta).unwrap();
        meta
    }

    fn bits(p: &[Pose]) -> Vec<u64> {
        p.iter().flatten().flatten().map(|v| v.to_bits()).collect()
    }

    /// Blocks of any size, put together, are the whole sequence, each block knowing where it
    /// starts; a stop from the callback ends the walk.
    #[test]
    fn blocks_put_together_are_the_whole_sequence() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        write_sequence(&path, 23);
        let whole = load_sequence(&path).unwrap();
        assert_eq!((whole.frames(), whole.first_frame), (23, 0));
        for block in [1usize, 5, 22, 23, 24, 4096] {
            let mut got: Vec<SequenceData> = Vec::new();
            stream_sequence::<CoreError>(&path, block, |b| {
                got.push(b);
                Ok(())
            })
            .unwrap();
            assert_eq!(got.len(), 23usize.div_ceil(block), "block {block}");
            let mut at = 0;
            for b in &got {
                assert_eq!(b.first_frame, at, "block {block}");
                assert!(b.frames() <= block && b.frames() > 0);
                at += b.frames();
            }
            assert_eq!(at, 23);
            let cat = |f: &dyn Fn(&SequenceData) -> Vec<Pose>| {
                got.iter().flat_map(f).collect::<Vec<Pose>>()
            };
            assert_eq!(
                bits(&cat(&|b| b.wearer_released.clone())),
                bits(&whole.wearer_released)
            );
            assert_eq!(bits(&cat(&|b| b.wearer_pc.clone())), bits(&whole.wearer_pc));
            assert_eq!(
                bits(&cat(&|b| b.interactee_released.clone().unwrap())),
                bits(whole.interactee_released.as_ref().unwrap())
            );
            let conf: Vec<Vec<f64>> = got
                .iter()
                .flat_map(|b| b.wearer_confidence.clone().unwrap())
                .collect();
            assert_eq!(&conf, whole.wearer_confidence.as_ref().unwrap());
            let hom: Vec<Vec<f64>> = got.iter().flat_map(|b| b.homography.clone()).collect();
            assert_eq!(hom, whole.homography);
            let kp: Vec<u32> = got
                .iter()
                .flat_map(|b| b.keypoints.iter().map(|k| k.frame))
                .collect();
            assert_eq!(kp, (1..=23).collect::<Vec<u32>>());
            let sc: Vec<Vec<f32>> = got.iter().flat_map(|b| b.scene.clone().unwrap()).collect();
            assert_eq!(&sc, whole.scene.as_ref().unwrap());
            assert_eq!(got.iter().flat_map(|b| b.body_frames.clone()).count(), 23);
        }
        // the first pass over the released wearer poses sees the same poses, in order
        let mut first: Vec<Pose> = Vec::new();
        stream_wearer_released::<CoreError>(&path, |i, p, c| {
            assert_eq!(i, first.len());
            assert_eq!(
                c.map(<[f64]>::to_vec),
                Some(whole.wearer_confidence.as_ref().unwrap()[i].clone())
            );
            first.push(p.clone());
            Ok(())
        })
        .unwrap();
        assert_eq!(bits(&first), bits(&whole.wearer_released));
        // the callback's error ends the walk and comes back unchanged
        let mut seen = 0;
        let r = stream_sequence::<CoreError>(&path, 5, |_| {
            seen += 1;
            if seen == 2 {
                Err(CoreError::format(Path::new("x"), "stop"))
            } else {
                Ok(())
            }
        });
        assert!(r.unwrap_err().to_string().contains("stop"));
        assert_eq!(seen, 2);
    }

    /// A file whose frames are not in order loads whole, but cannot be read in blocks: an
    /// error naming the frames, not blocks with holes.
    #[test]
    fn frames_out_of_order_are_an_error_for_blocks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("o.mcap");
        write_frames(&path, 4, &[1, 3, 2, 4]);
        assert_eq!(load_sequence(&path).unwrap().frames(), 4);
        let e = stream_sequence::<CoreError>(&path, 2, |_| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("frame 2") && e.contains("frame 3") && e.contains("not in frame order"),
            "{e}"
        );
        let e = stream_wearer_released::<CoreError>(&path, |_, _, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not in frame order"), "{e}");
    }

    /// A sequence of no frames is one empty block.
    #[test]
    fn an_empty_sequence_is_one_empty_block() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.mcap");
        write_sequence(&path, 0);
        let mut blocks = Vec::new();
        stream_sequence::<CoreError>(&path, 8, |b| {
            blocks.push(b.frames());
            Ok(())
        })
        .unwrap();
        assert_eq!(blocks, vec![0]);
    }
}
