//! End-to-end tests of the TITA-PiPER stack live in `tests/`; they start the real binaries.
