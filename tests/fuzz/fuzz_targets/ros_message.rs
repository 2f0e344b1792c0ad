#![no_main]
//! ROS 2 CDR payloads as a bag delivers them: byte 0 picks the message type, the rest is
//! the payload (encapsulation header included).
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use you2me_ingest::rosbag::{decode_image, decode_skeletons, SkeletonFrame};

const KINDS: [&str; 4] = [
    "visualization_msgs/msg/MarkerArray",
    "geometry_msgs/msg/PoseArray",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
];

fuzz_target!(|data: &[u8]| {
    let Some((&k, payload)) = data.split_first() else { return };
    let kind = KINDS[k as usize % KINDS.len()];
    let storage = Path::new("fuzz.db3");
    if kind.starts_with("sensor_msgs") {
        // OpenCV's decoders only on small inputs (as jpeg_header does)
        if payload.len() <= 32 << 10 {
            if let Ok((t, img, _)) = decode_image(kind, payload, 7, 0, storage) {
                assert!(t.is_finite());
                let _ = img;
            }
        }
    } else if let Ok(people) = decode_skeletons(kind, "/t", payload, 7, SkeletonFrame::Optical, 1, storage) {
        for (_, t, pose) in people {
            assert!(t.is_finite());
            if let Some(p) = pose {
                assert_eq!(p.len(), 25);
            }
        }
    }
});
