#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

// Both entry points take a byte slice: no file needed.
fuzz_target!(|data: &[u8]| {
    let p = Path::new("imxx1.jpg");
    if let Ok((w, h)) = you2me_ingest::jpeg::jpeg_size(p, data) {
        assert!(w > 0 && h > 0);
    }
    // OpenCV's decoder is slow on big inputs and allocates by the header's size: only
    // small inputs go to it (libFuzzer's -max_len keeps them small anyway).
    if data.len() <= 32768 {
        if let Ok(f) = you2me_ingest::jpeg::thumbnail_feature(p, data) {
            assert_eq!(f.len(), 64);
            assert!(f.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }
});
