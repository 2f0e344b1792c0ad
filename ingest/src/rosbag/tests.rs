//! Bags built by hand, in both storage formats.

use super::*;

fn cdr_le(body: &[u8]) -> Vec<u8> {
    let mut v = vec![0, 1, 0, 0];
    v.extend_from_slice(body);
    v
}

#[test]
fn pose_array_decodes_with_alignment_after_the_header() {
    // stamp (8), frame_id "k\0" (4 + 2), pad to 8 from the body start, 25 poses
    let mut b = Vec::new();
    b.extend_from_slice(&5i32.to_le_bytes());
    b.extend_from_slice(&7u32.to_le_bytes());
    b.extend_from_slice(&2u32.to_le_bytes());
    b.extend_from_slice(b"k\0");
    while b.len() % 4 != 0 {
        b.push(0);
    }
    b.extend_from_slice(&25u32.to_le_bytes());
    for j in 0..25 {
        while b.len() % 8 != 0 {
            b.push(0);
        }
        for v in [j as f64, 1.0, 2.0, 0.0, 0.0, 0.0, 1.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    let s = decode_skeletons(
        "geometry_msgs/msg/PoseArray",
        "/p",
        &cdr_le(&b),
        0,
        SkeletonFrame::Optical,
        1,
        Path::new("x.db3"),
    )
    .unwrap();
    let pose = s[0].2.as_ref().unwrap();
    assert!((s[0].1 - 5.000000007).abs() < 1e-12);
    assert_eq!(pose[3], [-3.0, -1.0, 2.0]);
    let e = decode_skeletons(
        "geometry_msgs/msg/PoseArray",
        "/p",
        &cdr_le(&b[..40]),
        0,
        SkeletonFrame::Kinect,
        4,
        Path::new("x.db3"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("x.db3") && e.contains("/p message 4"), "{e}");
}

#[test]
fn lengths_beyond_the_payload_are_refused_before_allocating() {
    // CompressedImage whose frame_id claims 4 GiB, then one whose data count does
    let mut b = Vec::new();
    b.extend_from_slice(&[0u8; 8]);
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    let e = compressed_image(&cdr_le(&b)).err().unwrap();
    assert!(e.contains("cannot fit"), "{e}");
    let mut b = vec![0u8; 8];
    b.extend_from_slice(&1u32.to_le_bytes());
    b.push(0);
    b.extend_from_slice(&[0, 0, 0]);
    b.extend_from_slice(&5u32.to_le_bytes());
    b.extend_from_slice(b"jpeg\0");
    b.extend_from_slice(&[0, 0, 0]);
    b.extend_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
    let e = compressed_image(&cdr_le(&b)).err().unwrap();
    assert!(e.contains("cannot fit"), "{e}");
    // big-endian payloads decode too
    let mut be = vec![0u8, 0, 0, 0];
    be.extend_from_slice(&3i32.to_be_bytes());
    be.extend_from_slice(&9u32.to_be_bytes());
    be.extend_from_slice(&1u32.to_be_bytes());
    be.push(0);
    be.extend_from_slice(&[0, 0, 0]);
    be.extend_from_slice(&0u32.to_be_bytes());
    let p = pose_array(&be).unwrap();
    assert_eq!(
        (p.header.stamp.sec, p.header.stamp.nanosec, p.poses.len()),
        (3, 9, 0)
    );
}
