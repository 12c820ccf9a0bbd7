//! Heap bytes an idle session holds, counted by a global allocator (exact and
//! machine-independent, where the resident size of `benches/service_measure.rs` includes the
//! allocator's pages and fragmentation):
//!
//! ```sh
//! cargo run --release --example session_memory
//! ```
//!
//! It prints the bytes live after building `COUNT` sessions of each kind — the `Session` alone
//! (`session::Session::new`) and as the server registers it (`server::registry::Registry::create`
//! on the in-memory store: the entry, its state, its id and the map's slot) — divided by
//! `COUNT`, with the allocations that make them.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, AtomicUsize, Ordering};

use riccati_pnt::server::Limits;
use riccati_pnt::server::registry::Registry;
use riccati_pnt::session::Session;
use riccati_pnt::wire;

/// `System`, counting the bytes and blocks live.
struct Counting;

static BYTES: AtomicIsize = AtomicIsize::new(0);
static BLOCKS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to `System` unchanged; the counters are only read.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        BYTES.fetch_add(layout.size() as isize, Ordering::Relaxed);
        BLOCKS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        BYTES.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        BLOCKS.fetch_sub(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        BYTES.fetch_add(new_size as isize - layout.size() as isize, Ordering::Relaxed);
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

const COUNT: usize = 1000;

fn live() -> (isize, usize) {
    (BYTES.load(Ordering::Relaxed), BLOCKS.load(Ordering::Relaxed))
}

fn report(what: &str, before: (isize, usize)) {
    let (bytes, blocks) = live();
    let per = (bytes - before.0) as f64 / COUNT as f64;
    let blocks = (blocks - before.1) as f64 / COUNT as f64;
    println!("{what:<58} {per:>7.0} B ({:.2} KiB) in {blocks:.1} allocations", per / 1024.0);
}

fn main() {
    let configs = [
        ("clock_bias, by system (the default)", r#"{"model": "clock_bias", "dimension": 3}"#),
        ("clock_bias, single clock", r#"{"model": "clock_bias", "dimension": 3, "clock_groups": "single"}"#),
        (
            "range (paper §III)",
            r#"{"model": "range", "dimension": 3, "tuning": {"paper": {"k": 1, "v": 1, "q": 1, "p0": 1}}}"#,
        ),
    ];
    for (name, json) in configs {
        let config: wire::SessionConfig = wire::decode(json).expect("a valid session object");
        let before = live();
        let sessions: Vec<Session> = (0..COUNT).map(|_| Session::new(config.clone()).expect("a session")).collect();
        report(&format!("Session::new: {name}"), before);
        drop(sessions);
    }
    let runtime = tokio::runtime::Builder::new_current_thread().build().expect("a runtime");
    let _guard = runtime.enter();
    let registry = Registry::default();
    let limits = Limits::default();
    let sockets = tokio_util::sync::CancellationToken::new();
    let config: wire::SessionConfig = wire::decode(configs[0].1).expect("a valid session object");
    let before = live();
    let entries: Vec<_> =
        (0..COUNT).map(|_| registry.create(config.clone(), &limits, &sockets).expect("a session").0).collect();
    report("Registry::create: clock_bias, by system", before);
    drop(entries);
}
