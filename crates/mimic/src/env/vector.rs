//! Vector environments (placeholder module filled in below).
