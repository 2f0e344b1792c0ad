#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::put("imxx1_keypoints.json", data);
    if let Ok(d) = you2me_ingest::openpose::read(&p) {
        assert_eq!(d.keypoints.len(), 75);
        let _ = you2me_ingest::openpose::detect_scale([&d]);
    }
});
