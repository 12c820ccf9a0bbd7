//! test encoder
