//! Shared by integration tests (`mod common;`): a global allocator that counts allocations, so
//! a test can assert a code path allocates nothing (install with `#[global_allocator] static
//! GLOBAL: common::Counting = common::Counting;`), [`vehicle`], a MAVLink client of the real
//! binary, and [`tlog`], reading what it logged and sent. Each test binary uses part of it, hence the dead-code allowance.
#![allow(dead_code)]

pub mod tlog;
pub mod vehicle;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts every allocation and reallocation made through it.
pub struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

/// Allocations so far.
pub fn allocations() -> u64 {
    ALLOCS.load(Ordering::SeqCst)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
