//! FNV-1a over 64-bit words: the golden tests' hash of f64 bit patterns.

/// FNV-1a over 64-bit words.
pub struct Fnv(pub u64);

impl Fnv {
    /// The offset basis.
    pub fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    /// Folds in one word, byte by byte (little-endian).
    pub fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Folds in the bit pattern of `x`.
    #[allow(dead_code)] // not every golden test hashes floats through it
    pub fn f(&mut self, x: f64) {
        self.word(x.to_bits());
    }
}
