#![no_main]
//! Raw skeleton streams: the Kinect CSV (byte 0 even) or one Panoptic hdPose3d frame (odd).
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&k, rest)) = data.split_first() else { return };
    if k % 2 == 0 {
        let p = common::put("kinect_skeleton.csv", rest);
        if let Ok(s) = you2me_features::read_kinect_csv(&p) {
            assert!(s.windows(2).all(|w| w[1].t_s > w[0].t_s));
            let y = you2me_features::trunk_rotation_series_kinect(&s);
            assert_eq!(y.len(), s.len());
        }
    } else {
        let d = common::scratch().join("hd");
        let _ = std::fs::create_dir_all(&d);
        std::fs::write(d.join("body3DScene_0.json"), rest).expect("write");
        if let Ok(f) = you2me_features::read_panoptic_hdpose(&d) {
            for fr in &f {
                let bodies: Vec<&you2me_features::PanopticBody> = fr.bodies.iter().collect();
                let _ = you2me_features::trunk_rotation_series_panoptic(&bodies);
            }
        }
    }
});
