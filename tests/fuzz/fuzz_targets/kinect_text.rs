#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    // byte-slice entry point first (no file needed)
    if let Ok(s) = std::str::from_utf8(data) {
        for tok in s.split_whitespace().take(64) {
            if let Some(v) = you2me_ingest::text::parse_number(tok) {
                assert!(v.is_nan() || v.is_finite());
            }
        }
        let _ = you2me_ingest::text::frame_number(s, "imxx", ".jpg");
    }
    let p = common::put("p1.txt", data);
    if let Ok(v) = you2me_ingest::text::numbers(&p) {
        assert!(v.iter().all(|x| x.is_nan() || x.is_finite()));
        let n = v.len();
        assert!(you2me_ingest::text::numbers_exact(&p, n).is_ok());
        assert!(you2me_ingest::text::numbers_exact(&p, n + 1).is_err());
    }
    let _ = you2me_ingest::text::numbers_exact(&p, 75);
});
