//! Readers for the unsynchronised skeleton streams of `unprocessed/`, and torso yaw.
//!
//! * `kinect_skeleton.csv`: a header `timestamp_s,joint0_x,joint0_y,joint0_z,...` then one
//!   line per sample: time in seconds on the Kinect's clock and 25 joints in Kinect v2 camera
//!   space (metres; X sensor-left, Y up, Z out of the sensor).
//! * `hdPose3d/body3DScene_{K}.json`: Panoptic JSON with `univTime` (ms) and `bodies`, each
//!   with `id` and `joints19` (x, y, z, confidence; cm, y down).

use crate::FeatureError;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use you2me_core::pose::panoptic_upright;

/// One Kinect body sample.
#[derive(Debug, Clone)]
pub struct KinectSample {
    pub t_s: f64,
    pub joints: [[f64; 3]; 25],
}

/// One Panoptic body in one frame.
#[derive(Debug, Clone)]
pub struct PanopticBody {
    pub id: i64,
    /// (x, y, z, confidence), centimetres, y down.
    pub joints: [[f64; 4]; 19],
}

/// One `body3DScene_{K}.json`.
#[derive(Debug, Clone)]
pub struct PanopticFrame {
    pub index: u64,
    pub univ_time_ms: f64,
    pub bodies: Vec<PanopticBody>,
}

/// Read a Kinect skeleton CSV (header line first; 76 comma-separated numbers per line).
pub fn read_kinect_csv(path: &Path) -> Result<Vec<KinectSample>, FeatureError> {
    KinectCsv::open(path)?.collect()
}

/// The samples of a Kinect skeleton CSV one line at a time, checked as [`read_kinect_csv`]
/// checks them (the header, 76 finite numbers per line, increasing times; errors name the
/// file and line), so a long recording can be read in passes without being held.
pub struct KinectCsv {
    path: std::path::PathBuf,
    lines: std::io::Lines<std::io::BufReader<std::fs::File>>,
    /// Lines read so far (the header is line 1).
    line: usize,
    last_t: Option<f64>,
    failed: bool,
}

impl KinectCsv {
    /// Open the file and check its header.
    pub fn open(path: &Path) -> Result<KinectCsv, FeatureError> {
        use std::io::BufRead;
        let io = |source| FeatureError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut lines = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?).lines();
        match lines.next().transpose().map_err(io)? {
            Some(h)
                if h.trim_start_matches('\u{feff}')
                    .trim()
                    .starts_with("timestamp") =>
            {
                let cols = h.split(',').count();
                if cols != 76 {
                    return Err(FeatureError::parse(
                        path,
                        1,
                        format!("header has {cols} columns, expected 76 (timestamp + 25 x 3)"),
                    ));
                }
            }
            Some(_) => {
                return Err(FeatureError::parse(
                    path,
                    1,
                    "expected a header starting with `timestamp`",
                ))
            }
            None => return Err(FeatureError::parse(path, 1, "empty file")),
        }
        Ok(KinectCsv {
            path: path.to_path_buf(),
            lines,
            line: 1,
            last_t: None,
            failed: false,
        })
    }

    fn parse(&mut self, line: &str) -> Result<Option<KinectSample>, FeatureError> {
        let (path, ln) = (&self.path, self.line);
        let line = line.trim();
        if line.is_empty() {
            return Ok(None);
        }
        let mut vals = [0.0f64; 76];
        let mut n = 0;
        for tok in line.split(',') {
            if n >= 76 {
                return Err(FeatureError::parse(path, ln, "more than 76 columns"));
            }
            vals[n] = tok.trim().parse::<f64>().map_err(|_| {
                FeatureError::parse(
                    path,
                    ln,
                    format!("column {}: `{tok}` is not a number", n + 1),
                )
            })?;
            if !vals[n].is_finite() {
                return Err(FeatureError::parse(
                    path,
                    ln,
                    format!("column {}: non-finite value", n + 1),
                ));
            }
            n += 1;
        }
        if n != 76 {
            return Err(FeatureError::parse(
                path,
                ln,
                format!("{n} columns, expected 76"),
            ));
        }
        if let Some(last) = self.last_t {
            if vals[0] <= last {
                return Err(FeatureError::parse(
                    path,
                    ln,
                    format!("timestamp {} does not increase (previous {last})", vals[0]),
                ));
            }
        }
        self.last_t = Some(vals[0]);
        let mut joints = [[0.0; 3]; 25];
        for (j, p) in joints.iter_mut().enumerate() {
            p.copy_from_slice(&vals[1 + 3 * j..4 + 3 * j]);
        }
        Ok(Some(KinectSample {
            t_s: vals[0],
            joints,
        }))
    }
}

impl Iterator for KinectCsv {
    type Item = Result<KinectSample, FeatureError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            let line = match self.lines.next()? {
                Ok(l) => l,
                Err(source) => {
                    self.failed = true;
                    return Some(Err(FeatureError::Io {
                        path: self.path.clone(),
                        source,
                    }));
                }
            };
            self.line += 1;
            match self.parse(&line) {
                Ok(Some(sample)) => return Some(Ok(sample)),
                Ok(None) => continue,
                Err(e) => {
                    self.failed = true;
                    return Some(Err(e));
                }
            }
        }
    }
}

#[derive(Deserialize)]
struct RawScene {
    #[serde(rename = "univTime")]
    univ_time: f64,
    #[serde(default)]
    bodies: Vec<RawBody>,
}

#[derive(Deserialize)]
struct RawBody {
    id: i64,
    joints19: Vec<f64>,
}

/// The `body3DScene_{K}.json` files of an `hdPose3d` folder, sorted by K, kept as numbers
/// (K and its digits), so that a long recording's listing costs 16 bytes a frame.
#[derive(Debug, Clone)]
pub struct PanopticFiles {
    dir: PathBuf,
    files: Vec<(u64, usize)>,
}

impl PanopticFiles {
    pub fn list(dir: &Path) -> Result<PanopticFiles, FeatureError> {
        let io = |source| FeatureError::Io {
            path: dir.to_path_buf(),
            source,
        };
        let mut files = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(io)? {
            let entry = entry.map_err(io)?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(digits) = name
                .strip_prefix("body3DScene_")
                .and_then(|s| s.strip_suffix(".json"))
            else {
                continue;
            };
            // plain digits only, so that the name can be rebuilt from the number
            if digits.is_empty() || !digits.bytes().all(|c| c.is_ascii_digit()) {
                continue;
            }
            if let Ok(k) = digits.parse::<u64>() {
                files.push((k, digits.len()));
            }
        }
        files.sort();
        if files.is_empty() {
            return Err(FeatureError::parse(dir, 0, "no body3DScene_{K}.json files"));
        }
        Ok(PanopticFiles {
            dir: dir.to_path_buf(),
            files,
        })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The path of file `i` (in K order; the folder itself past the last file).
    pub fn path(&self, i: usize) -> PathBuf {
        match self.files.get(i) {
            Some(&(k, width)) => self.dir.join(format!("body3DScene_{k:0width$}.json")),
            None => self.dir.clone(),
        }
    }

    /// File `i`, parsed and checked.
    pub fn read(&self, i: usize) -> Result<PanopticFrame, FeatureError> {
        let Some(&(index, _)) = self.files.get(i) else {
            return Err(FeatureError::parse(
                &self.dir,
                0,
                format!("file {} of {}: past the listing", i + 1, self.files.len()),
            ));
        };
        let path = self.path(i);
        let text = std::fs::read_to_string(&path).map_err(|source| FeatureError::Io {
            path: path.clone(),
            source,
        })?;
        let raw: RawScene = serde_json::from_str(&text)
            .map_err(|e| FeatureError::parse(&path, e.line(), e.to_string()))?;
        if !raw.univ_time.is_finite() {
            return Err(FeatureError::parse(&path, 1, "univTime is not finite"));
        }
        let mut bodies = Vec::with_capacity(raw.bodies.len());
        for b in raw.bodies {
            if b.joints19.len() != 76 {
                return Err(FeatureError::parse(
                    &path,
                    1,
                    format!(
                        "body {}: joints19 has {} numbers, expected 76",
                        b.id,
                        b.joints19.len()
                    ),
                ));
            }
            let mut joints = [[0.0; 4]; 19];
            for (j, p) in joints.iter_mut().enumerate() {
                p.copy_from_slice(&b.joints19[4 * j..4 * j + 4]);
            }
            bodies.push(PanopticBody { id: b.id, joints });
        }
        Ok(PanopticFrame {
            index,
            univ_time_ms: raw.univ_time,
            bodies,
        })
    }

    /// Every file in order, each checked to come after the previous one in time.
    pub fn walk(
        &self,
        mut f: impl FnMut(usize, PanopticFrame) -> Result<(), FeatureError>,
    ) -> Result<(), FeatureError> {
        let mut prev: Option<f64> = None;
        for i in 0..self.files.len() {
            let frame = self.read(i)?;
            if let Some(prev) = prev {
                if frame.univ_time_ms <= prev {
                    return Err(FeatureError::parse(
                        &self.path(i),
                        1,
                        format!(
                            "univTime {} does not increase (previous {prev})",
                            frame.univ_time_ms
                        ),
                    ));
                }
            }
            prev = Some(frame.univ_time_ms);
            f(i, frame)?;
        }
        Ok(())
    }
}

/// Read every `body3DScene_{K}.json` in `dir`, sorted by K (see [`PanopticFiles`] to read
/// them one at a time).
pub fn read_panoptic_hdpose(dir: &Path) -> Result<Vec<PanopticFrame>, FeatureError> {
    let files = PanopticFiles::list(dir)?;
    let mut out = Vec::with_capacity(files.len());
    files.walk(|_, frame| {
        out.push(frame);
        Ok(())
    })?;
    Ok(out)
}

/// Yaw (rad, about +up, positive = turning toward the body's left) of the shoulder line in a
/// right-handed y-up frame: `atan2(s_x, s_z)`, s = right shoulder - left shoulder. It differs
/// from the facing direction's yaw by a constant, so its rate is the torso's yaw rate.
fn yaw_of(left: [f64; 3], right: [f64; 3]) -> f64 {
    (right[0] - left[0]).atan2(right[2] - left[2])
}

/// Torso yaw from Kinect v2 joints (ShoulderLeft 4, ShoulderRight 8; camera space is
/// right-handed with Y up).
pub fn torso_yaw_kinect(joints: &[[f64; 3]; 25]) -> f64 {
    yaw_of(joints[4], joints[8])
}

/// Torso yaw from Panoptic joints19 (lShoulder 3, rShoulder 9), after turning the y-down
/// frame into y-up by a rotation of pi about x: (x, y, z) -> (x, -y, -z).
pub fn torso_yaw_panoptic(joints: &[[f64; 4]; 19]) -> f64 {
    let up = |p: [f64; 4]| panoptic_upright([p[0], p[1], p[2]]);
    yaw_of(up(joints[3]), up(joints[9]))
}

fn trunk_frame(
    up_from: [f64; 3],
    up_to: [f64; 3],
    left: [f64; 3],
    right: [f64; 3],
) -> Option<Matrix3<f64>> {
    let v = |p: [f64; 3]| Vector3::new(p[0], p[1], p[2]);
    let up = (v(up_to) - v(up_from)).try_normalize(1e-9)?;
    let l = v(left) - v(right);
    let l = (l - up * up.dot(&l)).try_normalize(1e-9)?;
    let f = l.cross(&up);
    Some(Matrix3::from_columns(&[l, up, f]))
}

/// The trunk's rotation about its own axes, integrated over the samples (rad, each starts at
/// 0): `[yaw about up (positive = turning left), pitch about left (positive = leaning
/// forward), roll about forward (positive = the left shoulder rising)]`. A chest camera turns
/// with the trunk, so these are what its image motion measures: when the trunk leans, rotation
/// about the world vertical and about the trunk's up axis differ, and pitch or roll leak into a
/// world-frame yaw. A sample whose trunk frame is degenerate repeats the previous value.
pub fn integrated_trunk_rotation(frames: &[Option<Matrix3<f64>>]) -> Vec<[f64; 3]> {
    let mut integrator = TrunkIntegrator::default();
    frames.iter().map(|f| integrator.push(*f)).collect()
}

/// [`integrated_trunk_rotation`] one sample at a time, for readers that do not hold the
/// samples.
#[derive(Debug, Clone, Default)]
pub struct TrunkIntegrator {
    acc: [f64; 3],
    last: Option<Matrix3<f64>>,
}

impl TrunkIntegrator {
    /// The next sample's trunk frame in; its integrated rotation out.
    pub fn push(&mut self, frame: Option<Matrix3<f64>>) -> [f64; 3] {
        if let (Some(a), Some(b)) = (self.last, frame) {
            // b's axes in a's frame (columns left, up, forward); small-angle rotation vector
            let r = a.transpose() * b;
            self.acc[0] += (r[(0, 2)] - r[(2, 0)]).atan2(r[(0, 0)] + r[(2, 2)]);
            self.acc[1] += (r[(2, 1)] - r[(1, 2)]).atan2(r[(1, 1)] + r[(2, 2)]);
            self.acc[2] += (r[(1, 0)] - r[(0, 1)]).atan2(r[(0, 0)] + r[(1, 1)]);
        }
        if frame.is_some() {
            self.last = frame;
        }
        self.acc
    }
}

/// Integrated trunk rotation (see [`integrated_trunk_rotation`]; up SpineMid 1 -> SpineShoulder
/// 20, left from the shoulders 4 and 8) of Kinect samples.
pub fn trunk_rotation_series_kinect(samples: &[KinectSample]) -> Vec<[f64; 3]> {
    let frames: Vec<Option<Matrix3<f64>>> = samples.iter().map(kinect_trunk_frame).collect();
    integrated_trunk_rotation(&frames)
}

/// One sample's part of [`trunk_rotation_series_kinect`] (for readers that do not hold the
/// samples): feed these, in order, to a [`TrunkIntegrator`].
pub fn kinect_trunk_frame(s: &KinectSample) -> Option<Matrix3<f64>> {
    trunk_frame(s.joints[1], s.joints[20], s.joints[4], s.joints[8])
}

/// Integrated trunk rotation (up BodyCenter 2 -> mid-shoulders; left from the shoulders 3 and 9)
/// of Panoptic bodies (y down, converted to y up).
pub fn trunk_rotation_series_panoptic(bodies: &[&PanopticBody]) -> Vec<[f64; 3]> {
    let frames: Vec<Option<Matrix3<f64>>> =
        bodies.iter().map(|b| panoptic_trunk_frame(b)).collect();
    integrated_trunk_rotation(&frames)
}

/// One body's part of [`trunk_rotation_series_panoptic`] (see [`TrunkIntegrator`]).
pub fn panoptic_trunk_frame(b: &PanopticBody) -> Option<Matrix3<f64>> {
    let up = |p: [f64; 4]| panoptic_upright([p[0], p[1], p[2]]);
    let (l, r) = (up(b.joints[3]), up(b.joints[9]));
    let mid = [
        (l[0] + r[0]) / 2.0,
        (l[1] + r[1]) / 2.0,
        (l[2] + r[2]) / 2.0,
    ];
    trunk_frame(up(b.joints[2]), mid, l, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinect_csv_errors_name_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("k.csv");
        let mut s = String::from("timestamp_s");
        for j in 0..25 {
            s.push_str(&format!(",joint{j}_x,joint{j}_y,joint{j}_z"));
        }
        s.push('\n');
        let row = |t: f64| format!("{t}{}\n", ",0.5".repeat(75));
        s.push_str(&row(0.0));
        s.push_str(&row(0.033));
        std::fs::write(&p, &s).unwrap();
        let v = read_kinect_csv(&p).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[1].t_s, 0.033);
        s.push_str("0.07,1,2\n");
        std::fs::write(&p, &s).unwrap();
        let e = read_kinect_csv(&p).unwrap_err().to_string();
        assert!(e.contains("k.csv:4:"), "{e}");
    }

    #[test]
    fn panoptic_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let j: Vec<String> = (0..76).map(|i| format!("{i}")).collect();
        std::fs::write(
            dir.path().join("body3DScene_0.json"),
            format!(
                "{{\"univTime\":100.5,\"bodies\":[{{\"id\":1,\"joints19\":[{}]}}]}}",
                j.join(",")
            ),
        )
        .unwrap();
        let v = read_panoptic_hdpose(dir.path()).unwrap();
        assert_eq!(v[0].bodies[0].joints[1], [4.0, 5.0, 6.0, 7.0]);
        std::fs::write(
            dir.path().join("body3DScene_1.json"),
            "{\"univTime\":\n oops}",
        )
        .unwrap();
        let e = read_panoptic_hdpose(dir.path()).unwrap_err().to_string();
        assert!(e.contains("body3DScene_1.json:2:"), "{e}");
    }

    #[test]
    fn yaw_turns_left_positive_in_both_conventions() {
        // facing +z with the left shoulder at +x (y up): a turn to the left by 0.1 rad
        let rot = |p: [f64; 3], a: f64| {
            [
                p[0] * a.cos() + p[2] * a.sin(),
                p[1],
                -p[0] * a.sin() + p[2] * a.cos(),
            ]
        };
        let (l, r) = ([0.2, 1.4, 0.0], [-0.2, 1.4, 0.0]);
        let mut k = [[0.0; 3]; 25];
        k[4] = l;
        k[8] = r;
        let y0 = torso_yaw_kinect(&k);
        k[4] = rot(l, 0.1);
        k[8] = rot(r, 0.1);
        assert!((torso_yaw_kinect(&k) - y0 - 0.1).abs() < 1e-12);
        let pan = |p: [f64; 3]| [100.0 * p[0], -100.0 * p[1], -100.0 * p[2], 0.8];
        let mut j = [[0.0; 4]; 19];
        j[3] = pan(l);
        j[9] = pan(r);
        let y0 = torso_yaw_panoptic(&j);
        j[3] = pan(rot(l, 0.1));
        j[9] = pan(rot(r, 0.1));
        assert!((torso_yaw_panoptic(&j) - y0 - 0.1).abs() < 1e-12);
    }
}
