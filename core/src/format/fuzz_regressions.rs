//! Inputs the fuzzer (tests/fuzz) found to abort or panic the reader; each must now be a clean
//! error.

/// Inputs the fuzzer (tests/fuzz) found to abort or panic the reader; each must now be a
/// clean error.
#[test]
fn fuzzer_findings_are_errors() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fuzz/artifacts/mcap_sequence");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        let p = e.path();
        assert!(super::load_sequence(&p).is_err(), "{}", p.display());
        let _ = super::inspect(&p);
        n += 1;
    }
    assert!(n >= 3, "artifacts missing in {}", dir.display());
}
