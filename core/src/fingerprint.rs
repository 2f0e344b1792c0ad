//! A small, stable fingerprint of training inputs, so a resumed run can tell whether a
//! checkpoint was made from the same data and settings. Not for security.

/// FNV-1a (64-bit).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    pub fn f32s(&mut self, v: &[f32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// The seed of one named random stream of a run: `seed`, the stream's `tag` and an `extra`
/// number (an epoch, a capture) hashed together, so streams never share draws.
pub fn mix(seed: u64, tag: &str, extra: u64) -> u64 {
    let mut h = Fnv::default();
    h.u64(seed);
    h.str(tag);
    h.u64(extra);
    h.finish()
}
