//! riccati-pnt
pub mod observability;
pub mod observer;
pub mod session;
pub mod sim;
pub mod wire;
