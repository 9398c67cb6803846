//! Integration tests of the MRFA workspace live in `tests/tests/`: one file per concept.
//! This crate has no code of its own.
