//! riccati-pnt
pub mod geodesy;
pub mod gnss;
pub mod observability;
pub mod observer;
pub mod persist;
pub mod reproduce;
pub mod server;
pub mod session;
pub mod sim;
pub mod store;
pub mod wire;
