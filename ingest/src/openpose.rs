//! OpenPose BODY_25 JSON (`imxx{N}_keypoints.json`): choosing the interactee's detection and
//! detecting the coordinate scale.
//!
//! Rule for 0, 1 or more people: the detection with the largest sum of keypoint confidences
//! (ties: the earlier one). The official model takes `people[0]`; summing confidences keeps a
//! spurious low-confidence detection listed first from replacing the interactee.

use crate::error::{IngestError, Result};
use crate::text;
use serde::Deserialize;
use std::path::Path;

/// More detections than this in one frame is not a two-person recording.
pub const MAX_PEOPLE: usize = 64;

#[derive(Deserialize)]
struct File {
    #[serde(default)]
    people: Vec<Person>,
}

#[derive(Deserialize)]
struct Person {
    #[serde(default)]
    pose_keypoints_2d: Vec<f64>,
}

/// The parsed detections of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub people: u32,
    pub chosen: Option<u32>,
    /// 75 numbers as in the file (pixels or [0,1]); zeros when nobody was chosen.
    pub keypoints: Vec<f64>,
}

pub fn read(path: &Path) -> Result<Detection> {
    let f: File = text::json(path)?;
    if f.people.len() > MAX_PEOPLE {
        return Err(IngestError::parse(
            path,
            format!("{} people (limit {MAX_PEOPLE})", f.people.len()),
        ));
    }
    let mut best: Option<(usize, f64)> = None;
    for (i, p) in f.people.iter().enumerate() {
        if p.pose_keypoints_2d.len() != 75 {
            return Err(IngestError::parse(
                path,
                format!(
                    "people[{i}].pose_keypoints_2d has {} values, BODY_25 needs 75",
                    p.pose_keypoints_2d.len()
                ),
            ));
        }
        if let Some(v) = p
            .pose_keypoints_2d
            .iter()
            .find(|v| !v.is_finite() || v.abs() > 1e6)
        {
            return Err(IngestError::parse(
                path,
                format!("people[{i}]: absurd keypoint value {v}"),
            ));
        }
        if p.pose_keypoints_2d
            .chunks_exact(3)
            .any(|k| k[2] < 0.0 || k[2] > 1.0 + 1e-6)
        {
            return Err(IngestError::parse(
                path,
                format!("people[{i}]: confidence outside [0, 1]"),
            ));
        }
        let score: f64 = p.pose_keypoints_2d.chunks_exact(3).map(|k| k[2]).sum();
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((i, score));
        }
    }
    Ok(match best {
        Some((i, _)) => Detection {
            people: f.people.len() as u32,
            chosen: Some(i as u32),
            keypoints: f.people[i].pose_keypoints_2d.clone(),
        },
        None => Detection {
            people: 0,
            chosen: None,
            keypoints: vec![0.0; 75],
        },
    })
}

/// The keypoint message of one frame: coordinates in pixels (files written with
/// `--keypoint_scale 3` are rescaled by the frame size), zeros when nobody was detected.
pub fn keypoints_msg(
    det: Option<&Detection>,
    scale: &str,
    frame: u32,
    width: u32,
    height: u32,
) -> you2me_core::format::KeypointsMsg {
    let mut keypoints = det
        .map(|d| d.keypoints.clone())
        .unwrap_or_else(|| vec![0.0; 75]);
    if scale == "unit" {
        for c in keypoints.chunks_exact_mut(3) {
            c[0] *= width as f64;
            c[1] *= height as f64;
        }
    }
    you2me_core::format::KeypointsMsg {
        frame,
        image_width: width,
        image_height: height,
        people: det.map(|d| d.people),
        chosen: det.and_then(|d| d.chosen),
        keypoints,
    }
}

/// `pixels` when coordinates exceed 1 anywhere, `unit` ([0,1], OpenPose --keypoint_scale 3)
/// otherwise. Sequences without any detection count as `pixels`.
pub fn detect_scale<'a>(detections: impl IntoIterator<Item = &'a Detection>) -> &'static str {
    let mut max: f64 = 0.0;
    let mut any = false;
    for d in detections {
        let (m, a) = scale_evidence(d);
        max = max.max(m);
        any |= a;
    }
    scale_of(max, any)
}

/// One detection's part of [`detect_scale`]: the largest |coordinate| of its detected
/// keypoints, and whether it has any.
pub fn scale_evidence(d: &Detection) -> (f64, bool) {
    let mut max: f64 = 0.0;
    let mut any = false;
    for k in d.keypoints.chunks_exact(3) {
        if k[2] > 0.0 {
            any = true;
            max = max.max(k[0].abs()).max(k[1].abs());
        }
    }
    (max, any)
}

/// The scale name from the evidence of every detection.
pub fn scale_of(max: f64, any: bool) -> &'static str {
    if any && max <= 1.0 + 1e-9 {
        "unit"
    } else {
        "pixels"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(conf: f64, x: f64) -> serde_json::Value {
        let mut kp = Vec::new();
        for _ in 0..25 {
            kp.extend([x, 10.0, conf]);
        }
        serde_json::json!({"person_id": [-1], "pose_keypoints_2d": kp, "face_keypoints_2d": []})
    }

    #[test]
    fn chooses_the_most_confident_person() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("imxx1_keypoints.json");
        let v =
            serde_json::json!({"version": 1.3, "people": [person(0.1, 5.0), person(0.8, 50.0)]});
        std::fs::write(&p, v.to_string()).unwrap();
        let d = read(&p).unwrap();
        assert_eq!((d.people, d.chosen), (2, Some(1)));
        assert_eq!(d.keypoints[0], 50.0);
        std::fs::write(&p, r#"{"version":1.3,"people":[]}"#).unwrap();
        let d = read(&p).unwrap();
        assert_eq!((d.people, d.chosen), (0, None));
        assert_eq!(detect_scale([&d]), "pixels");
    }

    #[test]
    fn malformed_files_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("imxx7_keypoints.json");
        std::fs::write(&p, r#"{"people":[{"pose_keypoints_2d":[1,2"#).unwrap();
        assert!(read(&p)
            .unwrap_err()
            .to_string()
            .contains("imxx7_keypoints.json"));
        std::fs::write(&p, r#"{"people":[{"pose_keypoints_2d":[1,2,0.5]}]}"#).unwrap();
        assert!(read(&p).unwrap_err().to_string().contains("75"));
        let deep = "[".repeat(5000);
        std::fs::write(&p, deep).unwrap();
        assert!(read(&p).is_err());
    }

    #[test]
    fn unit_scale_is_detected() {
        let d = Detection {
            people: 1,
            chosen: Some(0),
            keypoints: [0.5, 0.4, 0.9].repeat(25),
        };
        assert_eq!(detect_scale([&d]), "unit");
    }
}
