//! A deterministic xorshift64 generator for tests: reproducible on every
//! machine, no dependency.

pub struct XorShift64(u64);

impl XorShift64 {
    /// `seed` must not be 0 (xorshift's one fixed point).
    pub fn new(seed: u64) -> XorShift64 {
        assert_ne!(seed, 0, "xorshift needs a non-zero seed");
        XorShift64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut s = self.0;
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        self.0 = s;
        s
    }

    /// Uniform in [0, 1) (the top 53 bits).
    pub fn uniform(&mut self) -> f64 {
        unit(self.next_u64())
    }
}

/// The top 53 bits of `x` as a number in [0, 1).
pub fn unit(x: u64) -> f64 {
    (x >> 11) as f64 / (1u64 << 53) as f64
}
