//! One sequence's predictions file: truth and prediction skeletons, the video, the errors.

use crate::ViewerError;
use foxglove::messages::{
    line_primitive, Color, CompressedImage, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use foxglove::Encode;
use std::collections::BTreeMap;
use std::path::Path;
use you2me_core::format::{frame_time_ns, topics, FrameMcap, SequenceMeta, METRES_PER_SHOULDER};
use you2me_core::{Capture, PersonCentricPose};

/// Both skeletons of a frame, in the wearer's person-centric frame (`frame_id` `wearer`).
pub const SKELETON_TOPIC: &str = "/skeletons";
/// `/error/<protocol>`: `{"frame", "upper_cm", "lower_cm", "all_cm"}`, null where the protocol
/// scored no joint of that part in the frame.
pub const ERROR_SCHEMA: &str = "you2me.FrameError";

/// The colours of the two skeletons: the truth light grey, the prediction Paul Tol's rose.
const TRUTH_RGB: [f64; 3] = [0.85, 0.85, 0.85];
const PREDICTION_RGB: [f64; 3] = [0.8, 0.4, 0.47];
/// Joint sphere diameter and bone thickness, in metres.
const JOINT_M: f64 = 0.04;
const BONE_M: f64 = 0.015;

/// Writes one sequence's predictions MCAP, frame by frame, to a temporary file renamed into
/// place by [`PredictionsMcap::finish`] (dropped unfinished, it leaves nothing).
pub struct PredictionsMcap {
    file: FrameMcap,
    capture: Capture,
    fps: f64,
    skeletons: u16,
    image: u16,
    errors: BTreeMap<String, u16>,
    meta: BTreeMap<String, String>,
}

fn channel_of<T: Encode>(w: &mut FrameMcap, topic: &str) -> Result<u16, ViewerError> {
    let schema = T::get_schema()
        .ok_or_else(|| ViewerError::mcap(w.path(), format!("{topic}: the type has no schema")))?;
    Ok(w.add_channel(
        (&schema.name, &schema.encoding, &schema.data),
        topic,
        &T::get_message_encoding(),
    )?)
}

fn stamp(frame: u32, fps: f64) -> Timestamp {
    let ns = frame_time_ns(frame, fps);
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn colour(rgb: [f64; 3]) -> Color {
    Color {
        r: rgb[0],
        g: rgb[1],
        b: rgb[2],
        a: 1.0,
    }
}

fn point(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0] * METRES_PER_SHOULDER,
        y: p[1] * METRES_PER_SHOULDER,
        z: p[2] * METRES_PER_SHOULDER,
    }
}

/// One skeleton: a sphere per finite joint and a line list of the bones with both ends finite.
fn skeleton(
    capture: Capture,
    id: &str,
    pose: &PersonCentricPose,
    rgb: [f64; 3],
    at: Timestamp,
) -> SceneEntity {
    let finite = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());
    let spheres = pose
        .iter()
        .filter(|p| finite(p))
        .map(|p| {
            let c = point(*p);
            SpherePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 {
                        x: c.x,
                        y: c.y,
                        z: c.z,
                    }),
                    orientation: Some(Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }),
                size: Some(Vector3 {
                    x: JOINT_M,
                    y: JOINT_M,
                    z: JOINT_M,
                }),
                color: Some(colour(rgb)),
            }
        })
        .collect();
    let mut points = Vec::new();
    for &(a, b) in capture.joint_set().bones() {
        if let (Some(pa), Some(pb)) = (pose.get(a), pose.get(b)) {
            if finite(pa) && finite(pb) {
                points.push(point(*pa));
                points.push(point(*pb));
            }
        }
    }
    SceneEntity {
        timestamp: Some(at),
        frame_id: "wearer".into(),
        id: id.into(),
        spheres,
        lines: vec![LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(Pose {
                position: Some(Vector3::default()),
                orientation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            thickness: BONE_M,
            points,
            color: Some(colour(rgb)),
            ..Default::default()
        }],
        ..Default::default()
    }
}

impl PredictionsMcap {
    /// A predictions file for the sequence `meta` predicted by `method`, with one error topic
    /// per protocol.
    pub fn create(
        target: &Path,
        meta: &SequenceMeta,
        method: &str,
        protocols: &[&str],
    ) -> Result<PredictionsMcap, ViewerError> {
        let mut w = FrameMcap::create(target, meta.fps)?;
        let skeletons = channel_of::<SceneUpdate>(&mut w, SKELETON_TOPIC)?;
        let image = channel_of::<CompressedImage>(&mut w, topics::IMAGE)?;
        let error_schema = serde_json::to_vec(&serde_json::json!({
            "title": ERROR_SCHEMA,
            "type": "object",
            "properties": {
                "frame": {"type": "integer"},
                "upper_cm": {"type": ["number", "null"]},
                "lower_cm": {"type": ["number", "null"]},
                "all_cm": {"type": ["number", "null"]}
            }
        }))
        .map_err(|e| ViewerError::mcap(w.path(), e))?;
        let schema = w.add_schema(ERROR_SCHEMA, "jsonschema", &error_schema)?;
        let mut errors = BTreeMap::new();
        for p in protocols {
            let id = w.add_channel_on(schema, &format!("/error/{p}"), "json")?;
            errors.insert(p.to_string(), id);
        }
        let meta_record = BTreeMap::from([
            ("sequence".to_string(), meta.sequence.clone()),
            ("capture".to_string(), meta.capture.name().to_string()),
            ("activity".to_string(), meta.activity.key().to_string()),
            ("method".to_string(), method.to_string()),
            ("protocols".to_string(), protocols.join(",")),
            ("frames".to_string(), meta.frames.to_string()),
            (
                "tool_version".to_string(),
                you2me_core::TOOL_VERSION.to_string(),
            ),
        ]);
        Ok(PredictionsMcap {
            file: w,
            capture: meta.capture,
            fps: meta.fps,
            skeletons,
            image,
            errors,
            meta: meta_record,
        })
    }

    fn put(&mut self, channel: u16, frame: u32, data: &[u8]) -> Result<(), ViewerError> {
        Ok(self.file.put(channel, frame, data)?)
    }

    /// Frame `frame` (1-based): both skeletons, and the chest-camera JPEG when there is one.
    pub fn frame(
        &mut self,
        frame: u32,
        truth: &PersonCentricPose,
        prediction: &PersonCentricPose,
        jpeg: Option<&[u8]>,
    ) -> Result<(), ViewerError> {
        let at = stamp(frame, self.fps);
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![
                skeleton(self.capture, "truth", truth, TRUTH_RGB, at),
                skeleton(self.capture, "prediction", prediction, PREDICTION_RGB, at),
            ],
        };
        let mut buf = Vec::new();
        update
            .encode(&mut buf)
            .map_err(|e| ViewerError::mcap(self.file.path(), e))?;
        self.put(self.skeletons, frame, &buf)?;
        if let Some(jpeg) = jpeg {
            let image = CompressedImage {
                timestamp: Some(at),
                frame_id: "camera".into(),
                data: foxglove::bytes::Bytes::copy_from_slice(jpeg),
                format: "jpeg".into(),
            };
            buf.clear();
            image
                .encode(&mut buf)
                .map_err(|e| ViewerError::mcap(self.file.path(), e))?;
            self.put(self.image, frame, &buf)?;
        }
        Ok(())
    }

    /// The per-frame errors of `protocol` (cm; NaN where no joint of a part was scored).
    pub fn errors(
        &mut self,
        protocol: &str,
        frame: u32,
        upper_cm: f64,
        lower_cm: f64,
        all_cm: f64,
    ) -> Result<(), ViewerError> {
        let Some(&channel) = self.errors.get(protocol) else {
            return Err(ViewerError::mcap(
                self.file.path(),
                format!("no error topic for protocol {protocol}"),
            ));
        };
        let value = |v: f64| v.is_finite().then_some(v);
        let data = serde_json::to_vec(&serde_json::json!({
            "frame": frame,
            "upper_cm": value(upper_cm),
            "lower_cm": value(lower_cm),
            "all_cm": value(all_cm),
        }))
        .map_err(|e| ViewerError::mcap(self.file.path(), e))?;
        self.put(channel, frame, &data)
    }

    /// Write the metadata record (`you2me.predictions`) and the summary, and rename the file
    /// into place.
    pub fn finish(self) -> Result<(), ViewerError> {
        Ok(self.file.finish("you2me.predictions", self.meta)?)
    }
}
