#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::put("r1.txt", data);
    for joints in [25usize, 19] {
        if let Ok(pose) = you2me_baselines::external::read_pose_file(&p, joints) {
            assert_eq!(pose.len(), joints);
            // NaN marks a frame not predicted; an infinity is refused
            assert!(pose.iter().flatten().all(|v| !v.is_infinite()));
        }
    }
});
