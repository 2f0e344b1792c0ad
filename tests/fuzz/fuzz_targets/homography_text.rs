#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

// Input: first byte picks the frame count (0..=40) and the file numbering offset; the rest is
// split on 0x00 into up to 4 files h{K}.txt.
fuzz_target!(|data: &[u8]| {
    let Some((&head, rest)) = data.split_first() else { return };
    let frames = (head % 41) as u32;
    let offset = (head >> 6) as u32; // 0..=3
    let mut numbers = Vec::new();
    for (i, part) in rest.split(|&b| b == 0).take(4).enumerate() {
        let k = offset + 2 * i as u32;
        common::put(&format!("h{k}.txt"), part);
        numbers.push(k);
    }
    let files = you2me_ingest::numbered::NumberedFiles::new(common::scratch(), "h", ".txt", numbers);
    if let Ok(s) = you2me_ingest::homography::read_stacks(&files, frames) {
        assert_eq!(s.values.len(), frames as usize);
        assert_eq!(s.sources.len(), frames as usize);
        for v in &s.values {
            assert_eq!(v.len(), 135, "every stack has 135 numbers");
        }
    }
    for (_, p) in files.iter() {
        let _ = std::fs::remove_file(p);
    }
});
