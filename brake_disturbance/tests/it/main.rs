//! Disturbance generator tests: one module per behaviour, linked into one test binary so the
//! suite links once per package.

mod bad_inputs;
