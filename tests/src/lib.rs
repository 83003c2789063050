//! Helpers shared by the system tests in `tests/tests/`: they start the real binaries over a bus.
#![deny(missing_docs)]
