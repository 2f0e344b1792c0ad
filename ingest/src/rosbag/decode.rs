//! Messages into the sequence's values: timestamps, skeletons in the Kinect frame, images into JPEG
//! and the homography input.

use super::*;

pub(crate) fn stamp_s(h: &Header, log_ns: u64) -> f64 {
    if h.stamp.sec == 0 && h.stamp.nanosec == 0 {
        log_ns as f64 * 1e-9
    } else {
        h.stamp.sec as f64 + h.stamp.nanosec as f64 * 1e-9
    }
}

pub(crate) fn to_kinect(p: &Point, frame: SkeletonFrame) -> [f64; 3] {
    match frame {
        SkeletonFrame::Kinect => [p.x, p.y, p.z],
        // optical (x right, y down) -> Kinect camera space (x left, y up): half a turn about z
        SkeletonFrame::Optical => [-p.x, -p.y, p.z],
    }
}

/// A decoded image message (`kind` its ROS type): the time (s) and the BGR (or grey) pixels;
/// the JPEG bytes when it was one. Errors name `storage` and the image index.
pub fn decode_image(
    kind: &str,
    data: &[u8],
    log_ns: u64,
    index: usize,
    storage: &Path,
) -> Result<(f64, Mat, Option<Vec<u8>>)> {
    let bad = |m: String| IngestError::parse(storage, format!("image {index}: {m}"));
    let cdr_bad = |e: String| bad(format!("CDR: {e}"));
    match kind {
        "sensor_msgs/msg/CompressedImage" => {
            let m = compressed_image(data).map_err(cdr_bad)?;
            let img = opencv::imgcodecs::imdecode(
                &Vector::<u8>::from_slice(m.data),
                opencv::imgcodecs::IMREAD_COLOR,
            )
            .map_err(|e| bad(e.to_string()))?;
            if img.empty() {
                return Err(bad(format!(
                    "format {:?}: OpenCV could not decode it",
                    m.format
                )));
            }
            let is_jpeg = m.data.starts_with(&[0xFF, 0xD8]);
            Ok((
                stamp_s(&m.header, log_ns),
                img,
                is_jpeg.then(|| m.data.to_vec()),
            ))
        }
        "sensor_msgs/msg/Image" => {
            let m = image(data).map_err(cdr_bad)?;
            let (w, h, step) = (m.width as usize, m.height as usize, m.step as usize);
            let (channels, code) = match m.encoding.as_str() {
                "bgr8" => (3, None),
                "rgb8" => (3, Some(opencv::imgproc::COLOR_RGB2BGR)),
                "mono8" => (1, None),
                "bgra8" => (4, Some(opencv::imgproc::COLOR_BGRA2BGR)),
                "rgba8" => (4, Some(opencv::imgproc::COLOR_RGBA2BGR)),
                other => {
                    return Err(bad(format!(
                        "encoding {other:?} (supported: bgr8, rgb8, mono8, bgra8, rgba8)"
                    )))
                }
            };
            if w == 0 || h == 0 || step < w * channels || m.data.len() < step * h {
                return Err(bad(format!(
                    "{w}x{h}, step {step}: {} data bytes do not fit",
                    m.data.len()
                )));
            }
            let typ = match channels {
                1 => opencv::core::CV_8UC1,
                3 => opencv::core::CV_8UC3,
                _ => opencv::core::CV_8UC4,
            };
            let mut img = Mat::new_rows_cols_with_default(
                h as i32,
                w as i32,
                typ,
                opencv::core::Scalar::all(0.0),
            )
            .map_err(|e| bad(e.to_string()))?;
            {
                let dst = img.data_bytes_mut().map_err(|e| bad(e.to_string()))?;
                for y in 0..h {
                    dst[y * w * channels..(y + 1) * w * channels]
                        .copy_from_slice(&m.data[y * step..y * step + w * channels]);
                }
            }
            if let Some(code) = code {
                let mut out = Mat::default();
                opencv::imgproc::cvt_color_def(&img, &mut out, code)
                    .map_err(|e| bad(e.to_string()))?;
                img = out;
            }
            Ok((stamp_s(&m.header, log_ns), img, None))
        }
        other => Err(bad(format!(
            "topic type {other}: expected sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image"
        ))),
    }
}

/// The time, size and 100x100 grey feature image of an image message. A JPEG is decoded at
/// reduced size in the DCT domain (its size read from the header), as for release frames;
/// anything else is decoded whole.
pub(crate) fn grey100_of_image(
    kind: &str,
    data: &[u8],
    log_ns: u64,
    index: usize,
    storage: &Path,
) -> Result<(f64, (u32, u32), Mat)> {
    let grey_err = |e| feature_err(storage, e);
    if kind == "sensor_msgs/msg/CompressedImage" {
        let m = compressed_image(data)
            .map_err(|e| IngestError::parse(storage, format!("image {index}: CDR: {e}")))?;
        if m.data.starts_with(&[0xFF, 0xD8]) {
            let size = jpeg::jpeg_size(storage, m.data)?;
            let grey = you2me_features::grey100_from_jpeg(m.data).map_err(grey_err)?;
            return Ok((stamp_s(&m.header, log_ns), size, grey));
        }
    }
    let (t, img, _) = decode_image(kind, data, log_ns, index, storage)?;
    let grey = you2me_features::grey100_from_bgr(&img).map_err(grey_err)?;
    Ok((t, (img.cols() as u32, img.rows() as u32), grey))
}

/// Skeleton samples of one message (`kind` its ROS type): (namespace or topic, time in s,
/// the 25 joints or `None` when the person is incomplete). Errors name `storage`, the topic
/// and the message index.
#[allow(clippy::type_complexity)]
pub fn decode_skeletons(
    kind: &str,
    topic: &str,
    data: &[u8],
    log_ns: u64,
    frame: SkeletonFrame,
    index: usize,
    storage: &Path,
) -> Result<Vec<(String, f64, Option<Pose>)>> {
    let bad = |m: String| IngestError::parse(storage, format!("{topic} message {index}: {m}"));
    match kind {
        "geometry_msgs/msg/PoseArray" => {
            let m = pose_array(data).map_err(|e| bad(format!("CDR: {e}")))?;
            let t = stamp_s(&m.header, log_ns);
            if m.poses.is_empty() {
                return Ok(vec![(topic.to_string(), t, None)]);
            }
            if m.poses.len() != JOINTS {
                return Err(bad(format!("{} poses, expected {JOINTS} (Kinect v2 joints)", m.poses.len())));
            }
            Ok(vec![(topic.to_string(), t, Some(m.poses.iter().map(|p| to_kinect(p, frame)).collect()))])
        }
        "visualization_msgs/msg/MarkerArray" => {
            // (ns, id, stamp, position) of every added marker, in either layout
            let decoded = marker_array(data, true).or_else(|e| marker_array(data, false).map_err(|_| e)).map_err(|e| bad(format!("CDR: {e}")))?;
            let markers: Vec<(String, i32, f64, [f64; 3])> =
                decoded.into_iter().filter(|k| k.action == 0).map(|k| (k.ns, k.id, stamp_s(&k.header, log_ns), to_kinect(&k.position, frame))).collect();
            let mut by_ns: BTreeMap<String, Vec<(i32, f64, [f64; 3])>> = BTreeMap::new();
            for (ns, id, t, p) in markers {
                by_ns.entry(ns).or_default().push((id, t, p));
            }
            Ok(by_ns
                .into_iter()
                .map(|(ns, mut v)| {
                    v.sort_by_key(|x| x.0);
                    let t = v[0].1;
                    let pose = (v.len() == JOINTS).then(|| v.iter().map(|x| x.2).collect());
                    (ns, t, pose)
                })
                .collect())
        }
        other => Err(bad(format!("topic type {other}: expected visualization_msgs/msg/MarkerArray or geometry_msgs/msg/PoseArray"))),
    }
}
