//! Monte Carlo statistics of the estimators against the Cramér–Rao bound and a reference EKF:
//! the table of the README's "Accuracy" section.
//!
//! ```sh
//! cargo run --release --example monte_carlo
//! ```
//!
//! The harness is the integration tests' own (`tests/integration/statistics.rs`), so these
//! figures and the asserted ones come from one code.

#[path = "../tests/integration/statistics.rs"]
mod statistics;

fn main() {
    println!(
        "| scenario | σ_ρ | runs | N | default RMS | pure observer RMS | Cramér–Rao bound | default / CRB | pure / CRB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, sigma_m) in [("gps-static", 1.0), ("room-static", 0.05)] {
        let at = [10, 100];
        let default = statistics::monte_carlo(name, sigma_m, 200, &at, true);
        let pure = statistics::monte_carlo(name, sigma_m, 200, &at, false);
        for (k, n) in at.iter().enumerate() {
            let ((ours, bound), (paper, _)) = (default[k], pure[k]);
            println!(
                "| {name} (static setting) | {sigma_m} m | 200 | {n} | {ours:.3} m | {paper:.3} m | {bound:.3} m | {:.2} | {:.1} |",
                ours / bound,
                paper / bound
            );
        }
    }
    let (ours, ekf) = statistics::moving_against_ekf("gps-moving", 1.0, 100, 300, 100);
    println!();
    println!(
        "gps-moving (default setting), 100 runs, epochs 100–299: default {ours:.3} m, EKF started at the truth {ekf:.3} m, ratio {:.2}",
        ours / ekf
    );
}
