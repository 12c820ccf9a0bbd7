//! Generates `src/geoid/egm96-15.i16`, the 15′ EGM96 geoid grid that
//! `riccati_pnt::geodesy::geoid_undulation_m` interpolates (provenance and format:
//! `src/geoid/README.md`).
//!
//! ```text
//! cargo run --release --example geoid_grid -- \
//!     ~/.cargo/registry/src/*/egm96-0.3.2/data/coefficients.txt src/geoid/egm96-15.i16
//! ```
//!
//! `cargo run --release --example geoid_grid -- --statistics` instead compares the crate's
//! interpolated grid (`riccati_pnt::geodesy::geoid_undulation_m`) with the synthesis at 20 000
//! uniformly random points on the sphere and prints the RMS and largest difference.
//!
//! The coefficients are NGA's EGM96 potential coefficients and Rapp's height-anomaly to
//! undulation correction coefficients as the `egm96` crate (0.3.2, Zlib) ships them,
//! `data/coefficients.txt`, one `[C, S, Ccorr, Scorr]` row per (n, m) (a dev-dependency here, so
//! the file is in the Cargo registry after any `cargo test`). The synthesis is the crate's
//! (D. Ineiev's port of NGA's F477 program: `radgra`, the normalised Legendre recursion, `hundu`),
//! reorganised so that a whole latitude row costs one Legendre evaluation: per row the sums over
//! the degree `n` are taken once for each order `m` (`C_m`, `S_m`), and every longitude is then
//! `Σ_m C_m cos mλ + S_m sin mλ`. The whole grid takes a few seconds instead of the ~17 CPU-minutes
//! of 1 038 240 calls of `egm96_compute_altitude_offset`; before writing, the program checks itself
//! against that function at 2 000 grid nodes (|difference| < 1 µm, else it fails).
//!
//! Altered from `egm96` 0.3.2 `src/algo.rs`, whose notice follows:
//!
//! Copyright (c) 2006 D.Ineiev <ineiev@yahoo.co.uk>
//! Copyright (c) 2020 Emeric Grange <emeric.grange@gmail.com>
//! Copyright (c) 2025 Micah Chambers <micahc.vt@gmail.com>
//!
//! This software is provided 'as-is', without any express or implied warranty. In no event will
//! the authors be held liable for any damages arising from the use of this software. Permission is
//! granted to anyone to use this software for any purpose, including commercial applications, and
//! to alter it and redistribute it freely, subject to the following restrictions: 1. The origin of
//! this software must not be misrepresented; you must not claim that you wrote the original
//! software. If you use this software in a product, an acknowledgment in the product documentation
//! would be appreciated but is not required. 2. Altered source versions must be plainly marked as
//! such, and must not be misrepresented as being the original software. 3. This notice may not be
//! removed or altered from any source distribution.

use std::f64::consts::PI;

/// Maximum degree and order.
const NMAX: usize = 360;
/// Grid: 15′ spacing, rows from 90° N to 90° S, columns from 0° E eastwards (360° not repeated).
const STEP_DEG: f64 = 0.25;
const ROWS: usize = 721;
const COLS: usize = 1440;
/// Stored unit: the value is `round(N / UNIT_M)` as a little-endian i16.
const UNIT_M: f64 = 0.005;

/// Index of (n, m) in the coefficient table (the crate's `k`).
fn k(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m + 1
}

fn read_coefficients(path: &str) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let rows: Vec<[f64; 4]> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let inner = line.trim().trim_end_matches(',').trim_start_matches('[').trim_end_matches(']');
            let v: Vec<f64> = inner.split(',').map(|f| f.trim().parse().expect("a number")).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    assert_eq!(rows.len(), k(NMAX, NMAX) + 1, "{path}: not the egm96 crate's coefficient table");
    rows
}

/// One latitude row of undulations (m) at longitudes `j · STEP_DEG`, j = 0…COLS−1.
fn row(lat_deg: f64, d: &[[f64; 4]], drts: &[f64], dirt: &[f64]) -> Vec<f64> {
    // radgra: geocentric radius, geocentric latitude and normal gravity (lon-independent).
    const A: f64 = 6378137.0;
    const E2: f64 = 0.00669437999013;
    const GEQT: f64 = 9.7803253359;
    const KG: f64 = 0.00193185265246;
    const GM: f64 = 0.3986004418e15;
    let lat = lat_deg.to_radians();
    let t1 = lat.sin().powi(2);
    let nrad = A / (1.0 - E2 * t1).sqrt();
    let t2 = nrad * lat.cos();
    let z = nrad * (1.0 - E2) * lat.sin();
    let re = (t2 * t2 + z * z).sqrt();
    let rlat = (z / t2.abs()).atan();
    let gr = GEQT * (1.0 + KG * t1) / (1.0 - E2 * t1).sqrt();
    let colat = PI / 2.0 - rlat;
    let (cothet, sithet) = (colat.cos(), colat.sin());

    // Fully normalised associated Legendre functions, the crate's recursion verbatim.
    let nmax1 = NMAX + 1;
    let mut p = vec![0.0; k(NMAX, NMAX) + 1];
    let mut rleg = vec![0.0; nmax1 + 2];
    let mut rlnn = vec![0.0; nmax1 + 2];
    rlnn[1] = 1.0;
    rlnn[2] = sithet * drts[3];
    for n1 in 3..=nmax1 {
        let n = n1 - 1;
        let n2 = 2 * n;
        rlnn[n1] = drts[n2 + 1] * dirt[n2] * sithet * rlnn[n];
    }
    for j in 1..=nmax1 {
        let m = j - 1;
        let (m1, m2, m3) = (m + 1, m + 2, m + 3);
        if m == 0 {
            rleg[1] = 1.0;
            rleg[2] = cothet * drts[3];
        } else if m == 1 {
            rleg[2] = rlnn[2];
            rleg[3] = drts[5] * cothet * rleg[2];
        }
        rleg[m1] = rlnn[m1];
        if m2 <= nmax1 {
            rleg[m2] = drts[m1 * 2 + 1] * cothet * rleg[m1];
            for n1 in m3..=nmax1 {
                let n = n1 - 1;
                if (m != 0 && n < 2) || (m == 1 && n < 3) {
                    continue;
                }
                let n2 = 2 * n;
                rleg[n1] = drts[n2 + 1]
                    * dirt[n + m]
                    * dirt[n - m]
                    * (drts[n2 - 1] * cothet * rleg[n1 - 1]
                        - drts[n + m - 1] * drts[n - m - 1] * dirt[n2 - 3] * rleg[n1 - 2]);
            }
        }
        for i in j..=nmax1 {
            p[(i - 1) * i / 2 + m + 1] = rleg[i];
        }
    }

    // hundu, summed over n once per order m: N = s Σ a^n P (C̄ cos + S̄ sin) + Σ P (Ccorr…)/100 − 0.53.
    let s = GM / (gr * re);
    let ar = A / re;
    let mut cm = vec![0.0; NMAX + 1];
    let mut sm = vec![0.0; NMAX + 1];
    let mut arn = ar;
    for n in 2..=NMAX {
        arn *= ar;
        for m in 0..=n {
            let kk = k(n, m);
            cm[m] += p[kk] * (s * arn * d[kk][2] + d[kk][0] / 100.0);
            sm[m] += p[kk] * (s * arn * d[kk][3] + d[kk][1] / 100.0);
        }
    }
    // Degrees 0 and 1 of the correction term.
    cm[0] += (d[1][0] + p[2] * d[2][0]) / 100.0 - 0.53;
    cm[1] += p[3] * d[3][0] / 100.0;
    sm[1] += p[3] * d[3][1] / 100.0;

    (0..COLS)
        .map(|j| {
            let lon = (j as f64 * STEP_DEG).to_radians();
            let (sin1, cos1) = lon.sin_cos();
            let (mut s_prev, mut c_prev) = (0.0, 1.0);
            let (mut s_cur, mut c_cur) = (sin1, cos1);
            let mut sum = cm[0];
            for m in 1..=NMAX {
                sum += cm[m] * c_cur + sm[m] * s_cur;
                let (s_next, c_next) = (2.0 * cos1 * s_cur - s_prev, 2.0 * cos1 * c_cur - c_prev);
                (s_prev, c_prev, s_cur, c_cur) = (s_cur, c_cur, s_next, c_next);
            }
            sum
        })
        .collect()
}

/// The grid as the crate interpolates it against the synthesis, at uniformly random points.
fn statistics() {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut worst, mut sum_sq, mut at) = (0.0_f64, 0.0, (0.0, 0.0));
    let count = 20_000;
    for _ in 0..count {
        let lat = (2.0 * uniform() - 1.0).asin().to_degrees();
        let lon = 360.0 * uniform() - 180.0;
        let grid = riccati_pnt::geodesy::geoid_undulation_m(lat, lon).expect("finite");
        let d = grid - egm96::egm96_compute_altitude_offset(lat, lon);
        if d.abs() > worst {
            (worst, at) = (d.abs(), (lat, lon));
        }
        sum_sq += d * d;
    }
    let rms = (sum_sq / count as f64).sqrt();
    println!("grid vs synthesis, {count} points: RMS {rms:.4} m, max {worst:.4} m at {at:?}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--statistics") {
        return statistics();
    }
    let [_, coefficients, out] = &args[..] else {
        eprintln!("usage: geoid_grid <egm96 crate's data/coefficients.txt> <output .i16 file>");
        std::process::exit(2);
    };
    let d = read_coefficients(coefficients);
    let mut drts = vec![0.0; 2 * NMAX + 2];
    let mut dirt = vec![0.0; 2 * NMAX + 2];
    for n in 1..=2 * NMAX + 1 {
        drts[n] = (n as f64).sqrt();
        dirt[n] = 1.0 / drts[n];
    }

    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let grid: Vec<Vec<f64>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (d, drts, dirt) = (&d, &drts, &dirt);
                scope.spawn(move || {
                    (t..ROWS)
                        .step_by(threads)
                        .map(|i| (i, row(90.0 - i as f64 * STEP_DEG, d, drts, dirt)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut rows = vec![Vec::new(); ROWS];
        for h in handles {
            for (i, r) in h.join().expect("a row thread") {
                rows[i] = r;
            }
        }
        rows
    });

    // Self-check against the crate's own synthesis at scattered nodes (poles included).
    let mut worst: f64 = 0.0;
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    for t in 0..2000 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let i = if t < 2 { t * (ROWS - 1) } else { (state >> 33) as usize % ROWS };
        let j = (state >> 13) as usize % COLS;
        let lon = j as f64 * STEP_DEG;
        let reference = egm96::egm96_compute_altitude_offset(90.0 - i as f64 * STEP_DEG, lon);
        worst = worst.max((reference - grid[i][j]).abs());
    }
    assert!(worst < 1e-6, "the row synthesis differs from egm96_compute_altitude_offset by {worst} m");

    let mut bytes = Vec::with_capacity(ROWS * COLS * 2);
    let (mut min, mut max, mut quant): (f64, f64, f64) = (f64::MAX, f64::MIN, 0.0);
    for r in &grid {
        for &n in r {
            let q = (n / UNIT_M).round();
            assert!(q.abs() <= i16::MAX as f64);
            quant = quant.max((q * UNIT_M - n).abs());
            (min, max) = (min.min(n), max.max(n));
            bytes.extend_from_slice(&(q as i16).to_le_bytes());
        }
    }
    std::fs::write(out, &bytes).unwrap_or_else(|e| panic!("{out}: {e}"));
    println!(
        "{out}: {ROWS} × {COLS} nodes, N from {min:.3} to {max:.3} m, quantisation ≤ {quant:.4} m, \
         row synthesis vs egm96_compute_altitude_offset ≤ {worst:.1e} m"
    );
}
