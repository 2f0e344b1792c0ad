#![no_main]
//! Imported scene features: `.npy` files (any version, dtype, order).
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::put("seq.npy", data);
    if let Ok(rows) = you2me_features::scene_from_npy(&p) {
        if let Some(first) = rows.first() {
            assert!(rows.iter().all(|r| r.len() == first.len()));
        }
    }
});
