//! Shared helpers of the core crate's integration tests.

pub mod pacmod_loop;
