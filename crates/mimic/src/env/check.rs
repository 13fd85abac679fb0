//! The environment contract checker (filled in below).
