//! The per-sample path allocates nothing: after a warm-up second (first-seen
//! message names, counters and log-once sets fill in), pushing more records
//! through deframer → decoder → reorder buffer allocates zero times. Counted
//! by a thread-local counting allocator (other tests run on other threads).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mavnav::config::Config;
use mavnav::fixture::synthetic_stream;
use mavnav::pipeline::{Event, Pipeline};
use mavnav::wire::frame::{Deframer, Record};

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

#[test]
fn steady_state_pipeline_allocates_nothing() {
    let bytes = synthetic_stream(6, false);
    let mut records: Vec<Record> = Vec::new();
    let mut d = Deframer::tlog("alloc");
    d.push(&bytes, &mut |r| records.push(*r));
    let (warm, rest) = records.split_at(records.len() / 3);
    let mut p = Pipeline::new(&Config::embedded_default());
    let mut samples = 0u64;
    let mut on_event = |e: &Event| {
        if let Event::Sample(_) = e {
            samples += 1;
        }
    };
    for r in warm {
        p.push_record(r, &mut on_event);
    }
    let before = allocs();
    for r in rest {
        p.push_record(r, &mut on_event);
    }
    let during = allocs() - before;
    assert!(samples > 1000);
    assert_eq!(during, 0, "allocations on the per-sample path");
    // The deframer too, fed in chunks once its buffer exists.
    let mut d = Deframer::tlog("alloc");
    d.push(&bytes[..100_000], &mut |_| {});
    let before = allocs();
    for c in bytes[100_000..].chunks(4096) {
        d.push(c, &mut |_| {});
    }
    assert_eq!(allocs() - before, 0, "allocations in the deframer");
}
