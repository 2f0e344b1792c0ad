#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::put("seq.mcap", data);
    let _ = you2me_core::format::read_meta(&p);
    if let Ok(d) = you2me_core::format::load_sequence(&p) {
        let n = d.frames();
        assert_eq!(d.wearer_released.len(), n);
        assert_eq!(d.homography.len(), n);
        assert_eq!(d.keypoints.len(), n);
    }
    let _ = you2me_core::format::inspect(&p);
    let _ = you2me_core::format::load_images(&p);
    // the same streaming reader as it serves ROS 2 bags in MCAP storage
    let _ = you2me_core::format::for_each_mcap_message::<you2me_core::CoreError>(&p, |_, _, _, _| Ok(()));
});
