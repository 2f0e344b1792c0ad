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
    // blocks of 3 frames (the streaming evaluation): in order, each no longer than asked
    let mut at = 0;
    let _ = you2me_core::format::stream_sequence::<you2me_core::CoreError>(&p, 3, |b| {
        assert_eq!(b.first_frame, at);
        assert!(b.frames() <= 3);
        assert_eq!(b.homography.len(), b.frames());
        at += b.frames();
        Ok(())
    });
    let _ = you2me_core::format::stream_wearer_released::<you2me_core::CoreError>(&p, |_, _, _| Ok(()));
    let _ = you2me_core::format::inspect(&p);
    let whole = you2me_core::format::load_images(&p);
    // the frames one at a time from the reader thread (DeconvNet's eval): no more frames than
    // the sequence has, then an error (a file with duplicate frames differs from the whole
    // read, which keeps the last image of a frame, so only the count is compared)
    if let Ok(mut stream) = you2me_core::format::ImageStream::open(&p) {
        let mut got = 0;
        while stream.next_frame().is_ok() {
            got += 1;
        }
        if let Ok(all) = &whole {
            assert!(got <= all.len());
        }
    }
    // the same streaming reader as it serves ROS 2 bags in MCAP storage
    let _ = you2me_core::format::for_each_mcap_message::<you2me_core::CoreError>(&p, |_, _, _, _| Ok(()));
});
