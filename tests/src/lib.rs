//! End-to-end tests of the clothfit binaries live in `tests/`.
