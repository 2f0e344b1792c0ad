#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::put("body3DScene_1.json", data);
    if let Ok(bodies) = you2me_ingest::panoptic::read_scene(&p) {
        for b in &bodies {
            assert_eq!(b.pose.len(), 19);
            assert_eq!(b.confidence.len(), 19);
        }
        // feed the bodies through the tracker as a short sequence
        let frames = vec![bodies.clone(), bodies];
        let _ = you2me_ingest::panoptic::track(&frames);
    }
});
