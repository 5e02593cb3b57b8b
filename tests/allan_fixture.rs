//! Comparison with `allantools` (Python), an independent implementation:
//! `tests/fixtures/allan_oadev.csv` was written by
//! `tests/fixtures/allan_oadev_fixture.py` (run once, see its header; Python
//! is not needed to run the tests). Both sides regenerate the same input
//! from the documented integer generator below, so no data file is stored.

use mavnav::allan::OverlappingAdev;

/// The fixture's input, bit-identical to the Python script: SplitMix64
/// uniforms `u = (z >> 11) · 2⁻⁵³`; `y_i = (u_i − ½) + w_i` with a random
/// walk `w_{i+1} = w_i + 0.01 (u'_i − ½)` (two draws per sample, in that order).
fn fixture_input(n: usize) -> Vec<f64> {
    let mut state: u64 = 20_261_212;
    let mut next = move || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut walk = 0.0;
    (0..n)
        .map(|_| {
            let y = (next() - 0.5) + walk;
            walk += 0.01 * (next() - 0.5);
            y
        })
        .collect()
}

const N: usize = 100_000;
const RATE_HZ: f64 = 100.0;

pub fn check_against_allantools() {
    let text = include_str!("fixtures/allan_oadev.csv");
    let y = fixture_input(N);
    let mut est = OverlappingAdev::new(1, 1 << 14);
    for v in &y {
        est.push(&[*v]);
    }
    let curve = est.curve(1.0 / RATE_HZ, 1);
    let mut checked = 0;
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("tau_s"))
    {
        let f: Vec<f64> = line.split(',').map(|s| s.trim().parse().unwrap()).collect();
        let (tau, adev, n) = (f[0], f[1], f[2] as u64);
        let p = curve
            .iter()
            .find(|p| (p.tau_s - tau).abs() < 1e-9 * tau)
            .unwrap_or_else(|| panic!("τ = {tau} s missing from our curve"));
        assert_eq!(p.n_terms, n, "τ = {tau}: term count");
        let rel = p.adev[0] / adev - 1.0;
        assert!(
            rel.abs() < 0.01,
            "τ = {tau} s: ours {}, allantools {adev} ({:+.3} %)",
            p.adev[0],
            rel * 100.0
        );
        checked += 1;
    }
    assert!(checked >= 12, "fixture has {checked} points");
}
