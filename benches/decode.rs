//! Decode throughput, frames/s, on a generated tlog (60 s of a PX4-like
//! stream: HIGHRES_IMU 200 Hz, baro, GPS, attitude; about 17 k frames):
//! - `deframe`: bytes → CRC-checked frames;
//! - `pipeline`: bytes → frames → samples → reorder buffer → events (the
//!   whole replay path minus file I/O).
//!
//! Run: `cargo bench --bench decode`.
//!
//! Measured 2026-12-13 on the shared 2-core build machine (load ≈ 1), with
//! the slicing-by-16 CRC: deframe median 23.9 M frames/s (fastest 25.7 M);
//! pipeline median 8.5 M frames/s (fastest 8.9 M).

use divan::counter::ItemsCount;
use mavnav::config::Config;
use mavnav::fixture::synthetic_stream;
use mavnav::pipeline::{Event, Pipeline};
use mavnav::wire::frame::Deframer;

fn main() {
    divan::main();
}

fn stream() -> (Vec<u8>, usize) {
    let bytes = synthetic_stream(60, false);
    let mut n = 0;
    let mut d = Deframer::tlog("bench");
    d.push(&bytes, &mut |_| n += 1);
    d.finish(&mut |_| n += 1);
    (bytes, n)
}

#[divan::bench]
fn deframe(b: divan::Bencher) {
    let (bytes, n) = stream();
    b.counter(ItemsCount::new(n)).bench(|| {
        let mut d = Deframer::tlog("bench");
        let mut count = 0usize;
        for chunk in bytes.chunks(64 * 1024) {
            d.push(chunk, &mut |r| count += r.frame.msgid as usize & 1);
        }
        d.finish(&mut |_| {});
        divan::black_box(count)
    });
}

#[divan::bench]
fn pipeline(b: divan::Bencher) {
    let (bytes, n) = stream();
    let cfg = Config::embedded_default();
    b.counter(ItemsCount::new(n)).bench(|| {
        let mut d = Deframer::tlog("bench");
        let mut p = Pipeline::new(&cfg);
        let mut samples = 0usize;
        let mut on_event = |e: &Event| {
            if let Event::Sample(_) = e {
                samples += 1;
            }
        };
        for chunk in bytes.chunks(64 * 1024) {
            d.push(chunk, &mut |r| p.push_record(r, &mut on_event));
        }
        d.finish(&mut |r| p.push_record(r, &mut on_event));
        p.finish(&mut on_event);
        divan::black_box(samples)
    });
}
