//! The one integration-test binary (`autotests = false`): end-to-end checks of the observer
//! on synthetic constellations and real data, the paper parameterisation, the uniqueness
//! test, and the command line.

mod cli;
mod durability;
mod earth_frame;
mod golden;
mod hostile;
mod measure;
mod observer;
mod paper_form;
mod paper_models;
mod paper_simulations;
mod real_data;
mod refinement;
mod rinex;
mod server;
mod statistics;
mod support;
mod tidy;
mod uniqueness;
