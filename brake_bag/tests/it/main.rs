//! brake_bag tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

mod bad_files_are_rejected;
#[allow(dead_code)]
mod common;
mod recover_unfinished_bag;
mod third_party_readers;
