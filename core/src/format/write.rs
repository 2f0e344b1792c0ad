//! Writing a sequence: [`SequenceWriter`], its channels and its JSON schemas.

use super::*;

/// Everything written for one frame.
pub struct FrameRecord<'a> {
    pub frame: u32,
    pub wearer_released: &'a ReleasedPose,
    pub wearer_confidence: Option<&'a [f64]>,
    pub wearer_body_id: Option<i64>,
    pub interactee_released: Option<&'a ReleasedPose>,
    pub interactee_confidence: Option<&'a [f64]>,
    pub interactee_body_id: Option<i64>,
    pub keypoints: &'a KeypointsMsg,
    pub homography: &'a HomographyMsg,
    pub scene: Option<(&'a str, &'a [f32])>,
    pub jpeg: Option<&'a [u8]>,
}

pub(crate) struct Channels {
    wearer_pc: u16,
    wearer: u16,
    interactee: u16,
    keypoints: u16,
    homography: u16,
    scene_feature: u16,
    image: u16,
    scene: u16,
}

/// Writes one sequence to `<target>.<pid>.tmp` and renames it to `target` in
/// [`finish`](Self::finish).
pub struct SequenceWriter {
    file: FrameMcap,
    channels: Channels,
    capture: Capture,
    fps: f64,
}

pub(crate) fn mcap_err(path: &Path, e: mcap::McapError) -> CoreError {
    CoreError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

pub(crate) fn json_schema(title: &str, properties: serde_json::Value) -> Vec<u8> {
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
        let mut w = FrameMcap::create(target, fps)?;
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
        let add = |w: &mut FrameMcap, name: &str, data: &[u8], topic: &str| -> Result<u16> {
            w.add_channel((name, "jsonschema", data), topic, "json")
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
            file: w,
            channels,
            capture,
            fps,
        })
    }

    fn put(&mut self, channel: u16, frame: u32, value: &impl Serialize) -> Result<()> {
        let data = serde_json::to_vec(value).map_err(|e| CoreError::Json {
            path: self.file.path().to_path_buf(),
            source: e,
        })?;
        self.file.put(channel, frame, &data)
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
            coordinates: PoseCoordinates::Released,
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
            coordinates: PoseCoordinates::PersonCentric,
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
                coordinates: PoseCoordinates::Released,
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
    pub fn finish(self, meta: &SequenceMeta) -> Result<()> {
        let mut map = BTreeMap::new();
        map.insert(
            "json".to_string(),
            serde_json::to_string(meta).map_err(|e| CoreError::Json {
                path: self.file.path().to_path_buf(),
                source: e,
            })?,
        );
        map.insert("sequence".into(), meta.sequence.clone());
        map.insert("capture".into(), meta.capture.name().into());
        map.insert("activity".into(), meta.activity.key().into());
        map.insert("frames".into(), meta.frames.to_string());
        map.insert("fps".into(), meta.fps.to_string());
        map.insert("tool_version".into(), meta.tool_version.clone());
        self.file.finish(METADATA_NAME, map)
    }
}

/// The size viewers draw the person-centric frame at: 1 shoulder width = 0.35 m (an adult's
/// shoulders), so that skeletons of every file of the project overlay.
pub const METRES_PER_SHOULDER: f64 = 0.35;

/// Both skeletons as a `foxglove.SceneUpdate`: line lists of bones, the wearer in its
/// person-centric frame scaled to metres ([`METRES_PER_SHOULDER`]), the interactee in the
/// same released coordinates transformed by the wearer's frame.
pub(crate) fn scene_update(
    capture: Capture,
    stamp: serde_json::Value,
    rec: &FrameRecord<'_>,
) -> serde_json::Value {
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
