//! Graph loading tests: every class of diagnostic, and valid graphs.
