//! brake_fuzz integration tests: the kept inputs replay without a panic, and a short
//! fixed-seed run of every target finds none.

mod replay;
mod short_run;
