//! The one integration-test binary (`autotests = false`): end-to-end checks of the observer
//! on synthetic constellations and real data, the paper parameterisation, the uniqueness
//! test, the command line, and the dashboard in a real browser.

mod cli;
mod dashboard;
mod durability;
mod earth_frame;
mod gnss_input;
mod golden;
mod hostile;
mod motion;
mod observer;
mod operations;
mod paper_form;
mod paper_models;
mod paper_simulations;
mod process;
mod real_data;
mod refinement;
mod rinex;
mod server;
mod statistics;
mod support;
mod tidy;
mod uniqueness;
