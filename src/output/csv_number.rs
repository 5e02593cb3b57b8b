//! The CSV number formatter of the estimates CSV: fixed-point decimals and
//! integers written straight into a row buffer, byte-identical to Rust's
//! `{:.N}`-style rounding of the scaled value (half away from zero, never
//! `-0`, `nan` outside the range) and deterministic on every machine, but
//! without a call per cell: SWAR digit extraction, fixed-size stores, and a
//! memo for cells that repeat from row to row. The schema is
//! `super::estimates_csv`'s.

/// Room kept for one row: 34 cells of at most 21 characters and a comma
/// (sign, 19 digits, point), and the state name. A power of two: the row
/// cursor is taken modulo it (see [`Cells::at`]).
pub(super) const MAX_ROW: usize = 1024;
/// The row buffer: a row, and room past its end for the widest fixed-size
/// store (a 24-byte memoized cell) at any cursor below `MAX_ROW`.
pub(super) const ROW_BUF: usize = MAX_ROW + 32;
const _: () = assert!(MAX_ROW.is_power_of_two());
/// `10^d` for the decimals used; exact in f64 (the same values `powi` gives).
const POW10_F64: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
/// "00", "01", … "99": two digits per division.
const DIGIT_PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// A cursor formatting cells into a buffer with room for a whole row.
pub(super) struct Cells<'a> {
    pub(super) b: &'a mut [u8; ROW_BUF],
    pub(super) pos: usize,
}

impl Cells<'_> {
    /// Where the next byte goes: the cursor, which a row never takes to
    /// `MAX_ROW` (the const assertion above), taken modulo `MAX_ROW` so that
    /// the compiler sees every fixed-size store below land inside the
    /// buffer and drops the bounds checks (3.6 % of a replay's instructions).
    #[inline(always)]
    fn at(&self) -> usize {
        self.pos & (MAX_ROW - 1)
    }

    #[inline(always)]
    pub(super) fn byte(&mut self, c: u8) {
        self.b[self.at()] = c;
        self.pos += 1;
    }

    #[inline(always)]
    pub(super) fn bytes(&mut self, s: &[u8]) {
        let at = self.at();
        self.b[at..at + s.len()].copy_from_slice(s);
        self.pos += s.len();
    }

    /// `n` in decimal with at least `point + 1` digits and a decimal point
    /// before the last `point` of them (none when `point` is 0).
    fn digits(&mut self, mut n: u64, point: usize) {
        let nd = (n.checked_ilog10().unwrap_or(0) as usize + 1).max(point + 1);
        let total = nd + usize::from(point > 0);
        let at = self.at();
        let out = &mut self.b[at..at + total];
        let mut i = total;
        let mut frac = point;
        // Digits after the point, then the point.
        while frac >= 2 {
            let r = (n % 100) as usize * 2;
            n /= 100;
            out[i - 2..i].copy_from_slice(&DIGIT_PAIRS[r..r + 2]);
            i -= 2;
            frac -= 2;
        }
        if frac == 1 {
            i -= 1;
            out[i] = b'0' + (n % 10) as u8;
            n /= 10;
        }
        if point > 0 {
            i -= 1;
            out[i] = b'.';
        }
        while i >= 2 {
            let r = (n % 100) as usize * 2;
            n /= 100;
            out[i - 2..i].copy_from_slice(&DIGIT_PAIRS[r..r + 2]);
            i -= 2;
        }
        if i == 1 {
            out[0] = b'0' + (n % 10) as u8;
        }
        self.pos += total;
    }

    /// `v` with exactly `D` (≤ 9) digits after the point: round half away
    /// from zero on the scaled value; no `-0`; `nan` for non-finite or
    /// out-of-range values (never produced by the estimator).
    #[inline(always)]
    fn fixed<const D: usize>(&mut self, v: f64) {
        match scaled::<D>(v) {
            Some(n) => self.scaled_int::<D, false>(n),
            None => self.bytes(b"nan"),
        }
    }

    /// [`Cells::fixed`] for a cell whose value seldom changes from one row
    /// to the next (biases change only at updates, σ only when `P` is
    /// propagated or updated: 75–95 % of rows repeat them): when the
    /// rounded value is the one `memo` holds, its text is copied instead of
    /// formatted again. The bytes are the same either way. The memo keeps
    /// the cell's text with its comma.
    #[inline(always)]
    pub(super) fn cell_memo<const D: usize>(&mut self, v: f64, memo: &mut CellMemo) {
        let Some(n) = scaled::<D>(v) else {
            self.bytes(b"nan,");
            return;
        };
        if memo.len > 0 && memo.n == n {
            let len = usize::from(memo.len);
            let at = self.at();
            self.b[at..at + MEMO_TEXT].copy_from_slice(&memo.text);
            self.pos += len;
            return;
        }
        let (start, at) = (self.pos, self.at());
        self.scaled_int::<D, true>(n);
        let len = self.pos - start;
        // The row buffer has room past the cell (MAX_ROW); every cell text
        // fits the memo, but a longer one would just not be kept.
        memo.len = if len <= MEMO_TEXT { len as u8 } else { 0 };
        memo.n = n;
        memo.text.copy_from_slice(&self.b[at..at + MEMO_TEXT]);
    }

    /// The scaled, rounded value `n` = round(v · 10^D) written as `n / 10^D`
    /// with exactly `D` decimals, then a comma when `COMMA`.
    #[inline(always)]
    fn scaled_int<const D: usize, const COMMA: bool>(&mut self, n: i64) {
        // The sign written unconditionally, kept only when negative (no
        // branch to mispredict on values that hover around zero).
        self.b[self.at()] = b'-';
        self.pos += usize::from(n < 0);
        let n = n.unsigned_abs();
        // The digits of n, most significant first (SWAR), leading zeros
        // dropped down to D + 1 digits, then the integer digits, the point
        // and the D decimals as fixed 8- or 16-byte stores, the cursor
        // advanced by the digits kept (the row buffer has the room).
        if D <= 7 && n < 100_000_000 {
            let raw = digits8(n as u32);
            let nd = (8 - (raw.trailing_zeros() / 8) as usize).max(D + 1);
            let v = (raw + ASCII_ZEROS_8) >> (8 * (8 - nd));
            let ni = nd - D;
            self.put8(v, ni);
            if D > 0 {
                // The point and the D decimals (and the comma, when it
                // fits) in one 8-byte store.
                let frac = ((v >> (8 * ni)) << 8) | u64::from(b'.');
                if COMMA && D <= 6 {
                    self.put8(frac | (u64::from(b',') << (8 * (D + 1))), D + 2);
                    return;
                }
                self.put8(frac, D + 1);
            }
            if COMMA {
                self.byte(b',');
            }
            return;
        }
        if n < 10_000_000_000_000_000 {
            let raw = digits16(n);
            let nd = (16 - (raw.trailing_zeros() / 8) as usize).max(D + 1);
            let v = (raw + ASCII_ZEROS) >> (8 * (16 - nd));
            let ni = nd - D;
            self.put16(v, ni);
            if D > 0 {
                self.byte(b'.');
                self.put16(v >> (8 * ni), D);
            }
        } else {
            self.digits(n, D); // beyond 16 digits: never in practice
        }
        if COMMA {
            self.byte(b',');
        }
    }

    /// Store 8 bytes (little-endian `v`) at the cursor; advance by `keep`.
    #[inline(always)]
    fn put8(&mut self, v: u64, keep: usize) {
        let at = self.at();
        self.b[at..at + 8].copy_from_slice(&v.to_le_bytes());
        self.pos += keep;
    }

    /// Store 16 bytes (little-endian `v`) at the cursor; advance by `keep`.
    #[inline(always)]
    fn put16(&mut self, v: u128, keep: usize) {
        let at = self.at();
        self.b[at..at + 16].copy_from_slice(&v.to_le_bytes());
        self.pos += keep;
    }

    /// An unsigned integer (SWAR up to 16 digits, as [`Cells::fixed`]).
    #[inline(always)]
    pub(super) fn uint(&mut self, n: u64) {
        if n < 10_000_000_000_000_000 {
            let raw = digits16(n);
            let nd = (16 - (raw.trailing_zeros() / 8) as usize).max(1);
            self.put16((raw + ASCII_ZEROS) >> (8 * (16 - nd)), nd);
        } else {
            self.digits(n, 0);
        }
    }

    /// A fixed-point cell and its comma.
    #[inline(always)]
    pub(super) fn cell<const D: usize>(&mut self, v: f64) {
        match scaled::<D>(v) {
            Some(n) => self.scaled_int::<D, true>(n),
            None => self.bytes(b"nan,"),
        }
    }
}

/// `round(v · 10^D)` (half away from zero), `None` for non-finite or
/// out-of-range values.
#[inline(always)]
fn scaled<const D: usize>(v: f64) -> Option<i64> {
    let x = v * POW10_F64[D];
    // |x| ≥ 2^53 is an integer, so testing before rounding is the same
    // as after.
    if !x.is_finite() || x.abs() >= 9.0e18 {
        return None;
    }
    Some(round_half_away(x))
}

/// Bytes of cell text a [`CellMemo`] keeps: the longest cell, sign, 19
/// digits, the point and the comma (22, from `Cells::digits`), fits.
const MEMO_TEXT: usize = 24;

/// The last text written for one column: its scaled value and bytes.
#[derive(Debug, Clone, Copy)]
pub(super) struct CellMemo {
    n: i64,
    /// 0: nothing kept.
    len: u8,
    text: [u8; MEMO_TEXT],
}

impl CellMemo {
    pub(super) const EMPTY: CellMemo = CellMemo {
        n: 0,
        len: 0,
        text: [0; MEMO_TEXT],
    };
}

/// b'0' in each of 16 (8) bytes.
const ASCII_ZEROS: u128 = 0x3030_3030_3030_3030_3030_3030_3030_3030;
const ASCII_ZEROS_8: u64 = 0x3030_3030_3030_3030;

/// The 8 decimal digits of `v < 10^8` as byte values 0–9, most significant
/// in the lowest byte (SWAR: split in 4-digit lanes of 32 bits, then 2-digit
/// lanes of 16 bits, then digits; each split is a multiply by a reciprocal,
/// `⌊x·5243/2^19⌋ = ⌊x/100⌋` for x < 10⁴ and `⌊x·103/2^10⌋ = ⌊x/10⌋` for
/// x < 100, with no carry between lanes).
#[inline(always)]
fn digits8(v: u32) -> u64 {
    let x = u64::from(v / 10_000) | (u64::from(v % 10_000) << 32);
    let q = ((x * 5243) >> 19) & 0x0000_007F_0000_007F;
    let z = q | ((x - q * 100) << 16);
    let t = ((z * 103) >> 10) & 0x000F_000F_000F_000F;
    t | ((z - t * 10) << 8)
}

/// The 16 decimal digits of `n < 10^16`, as [`digits8`] (zero-padded).
#[inline(always)]
fn digits16(n: u64) -> u128 {
    let hi = (n / 100_000_000) as u32;
    let lo = (n % 100_000_000) as u32;
    u128::from(digits8(hi)) | (u128::from(digits8(lo)) << 64)
}

/// `x.round() as i64` for |x| < 9e18, without the library call `round` is
/// on baseline x86-64 (no SSE4.1): truncate, then the fraction `x − trunc(x)`,
/// exact in f64, decides (half away from zero, as `f64::round`).
#[inline(always)]
fn round_half_away(x: f64) -> i64 {
    let t = x as i64;
    let frac = x - t as f64;
    // Branch-free: the fraction's side is as good as random in real data.
    t + i64::from(frac >= 0.5) - i64::from(frac <= -0.5)
}

/// Append `v` with exactly `decimals` (≤ 9) digits after the point (round
/// half away from zero on the scaled value; no `-0`). Much faster than
/// `{:.N}`, and just as deterministic. Non-finite values (never produced by
/// the estimator) are written as `nan`.
pub fn push_fixed(buf: &mut Vec<u8>, v: f64, decimals: u32) {
    let mut tmp = [0u8; ROW_BUF];
    let mut c = Cells {
        b: &mut tmp,
        pos: 0,
    };
    match decimals {
        0 => c.fixed::<0>(v),
        1 => c.fixed::<1>(v),
        2 => c.fixed::<2>(v),
        3 => c.fixed::<3>(v),
        4 => c.fixed::<4>(v),
        5 => c.fixed::<5>(v),
        6 => c.fixed::<6>(v),
        7 => c.fixed::<7>(v),
        8 => c.fixed::<8>(v),
        _ => c.fixed::<9>(v),
    }
    let n = c.pos;
    buf.extend_from_slice(&tmp[..n]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::{XorShift64, unit};

    fn fx(v: f64, d: u32) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, v, d);
        String::from_utf8(b).unwrap()
    }

    #[test]
    fn fixed_formatting() {
        assert_eq!(fx(1.5, 4), "1.5000");
        assert_eq!(fx(-0.00001, 4), "0.0000");
        assert_eq!(fx(-2.25, 1), "-2.3");
        assert_eq!(fx(47.397742123, 9), "47.397742123");
        assert_eq!(fx(-0.0123, 4), "-0.0123");
        assert_eq!(fx(0.0, 0), "0");
        assert_eq!(fx(123456.789, 2), "123456.79");
        assert_eq!(fx(f64::NAN, 3), "nan");
    }

    /// The formatter this one replaced (`{}` on the integer and fraction
    /// parts), kept as the reference: the output must be byte-identical.
    fn reference(v: f64, decimals: u32) -> String {
        let scaled = (v * 10f64.powi(decimals as i32)).round();
        if !scaled.is_finite() || scaled.abs() >= 9.0e18 {
            return "nan".into();
        }
        let mut n = scaled as i64;
        let sign = if n < 0 { "-" } else { "" };
        n = n.abs();
        let pow = 10i64.pow(decimals);
        if decimals == 0 {
            format!("{sign}{n}")
        } else {
            format!("{sign}{}.{:0w$}", n / pow, n % pow, w = decimals as usize)
        }
    }

    #[test]
    fn fixed_formatting_equals_the_reference_on_random_values() {
        let mut rng = XorShift64::new(0x2545_F491_4F6C_DD1D);
        for i in 0..200_000u32 {
            let mantissa = rng.uniform() - 0.5;
            let exp = (i % 23) as i32 - 12;
            let v = mantissa * 10f64.powi(exp);
            let d = i % 10;
            assert_eq!(fx(v, d), reference(v, d), "{v:e} with {d} decimals");
        }
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            9.999_999_999,
            1e17,
            -8.9e17,
            9.2e18,
            f64::INFINITY,
        ] {
            for d in 0..10 {
                assert_eq!(fx(v, d), reference(v, d), "{v:e} with {d} decimals");
            }
        }
    }

    /// `Cells::cell::<D>` (the point and comma stored with the decimals).
    fn cell_text(v: f64, d: u32) -> String {
        let mut b = [0u8; ROW_BUF];
        let mut c = Cells { b: &mut b, pos: 0 };
        match d {
            0 => c.cell::<0>(v),
            1 => c.cell::<1>(v),
            2 => c.cell::<2>(v),
            3 => c.cell::<3>(v),
            4 => c.cell::<4>(v),
            5 => c.cell::<5>(v),
            6 => c.cell::<6>(v),
            7 => c.cell::<7>(v),
            8 => c.cell::<8>(v),
            _ => c.cell::<9>(v),
        }
        let n = c.pos;
        String::from_utf8(b[..n].to_vec()).unwrap()
    }

    #[test]
    fn a_cell_is_the_reference_text_and_a_comma() {
        let mut rng = XorShift64::new(0x9E37_79B9_7F4A_7C15);
        for i in 0..200_000u32 {
            let mantissa = rng.uniform() - 0.5;
            let v = mantissa * 10f64.powi((i % 23) as i32 - 12);
            let d = i % 10;
            assert_eq!(
                cell_text(v, d),
                reference(v, d) + ",",
                "{v:e}, {d} decimals"
            );
        }
        for v in [0.0, -0.5, 9.999_999_999, 1e17, 9.2e18, f64::NAN] {
            for d in 0..10 {
                assert_eq!(
                    cell_text(v, d),
                    reference(v, d) + ",",
                    "{v:e}, {d} decimals"
                );
            }
        }
    }

    #[test]
    fn memoized_cells_write_the_same_text_as_formatting_each_time() {
        // Runs of repeated values, values that round to the memo's text,
        // sign changes, long values and non-finite ones, in sequence.
        let mut rng = XorShift64::new(0x9E37_79B9_7F4A_7C15);
        let mut memo4 = CellMemo::EMPTY;
        let mut memo7 = CellMemo::EMPTY;
        let mut v = 0.0f64;
        for i in 0..50_000u32 {
            let s = rng.next_u64();
            match s % 8 {
                0 => v = unit(s) - 0.5,
                1 => v += 1e-9,
                2 => v = -v,
                3 => v *= 1e6,
                4 => v = f64::NAN,
                5 => v = 1e17 * v.signum(),
                _ => {} // repeat
            }
            if !v.is_finite() && s % 8 != 4 {
                v = 0.25;
            }
            for (d, memo) in [(4usize, &mut memo4), (7, &mut memo7)] {
                let mut plain = [0u8; ROW_BUF];
                let mut memoized = [0u8; ROW_BUF];
                let mut a = Cells {
                    b: &mut plain,
                    pos: 0,
                };
                let mut b = Cells {
                    b: &mut memoized,
                    pos: 0,
                };
                if d == 4 {
                    a.cell::<4>(v);
                    b.cell_memo::<4>(v, memo);
                } else {
                    a.cell::<7>(v);
                    b.cell_memo::<7>(v, memo);
                }
                let (na, nb) = (a.pos, b.pos);
                assert_eq!(
                    &plain[..na],
                    &memoized[..nb],
                    "step {i}: {v:e}, {d} decimals"
                );
            }
        }
    }

    #[test]
    fn integers_are_plain_decimal() {
        for n in [
            0u64,
            7,
            10,
            99,
            1_000,
            123_456_789_012,
            9_999_999_999_999_999,
            u64::MAX,
        ] {
            let mut tmp = [0u8; ROW_BUF];
            let mut c = Cells {
                b: &mut tmp,
                pos: 0,
            };
            c.uint(n);
            let len = c.pos;
            assert_eq!(std::str::from_utf8(&tmp[..len]).unwrap(), n.to_string());
        }
    }
}
