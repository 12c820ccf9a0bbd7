//! The static uniqueness test through the JSON contract (`wire::check`, as `riccati-pnt check`
//! and `POST /v1/uniqueness` run it): verdicts on the paper's degenerate layouts and on random
//! ones, near-field and at GNSS scale, with both criteria (least-squares margin and σ_min of M)
//! agreeing on every case.

use nalgebra::{SVector, Vector2, Vector3};
use riccati_pnt::sim::{Rng, WalkerConstellation, layouts};
use riccati_pnt::wire::{self, CheckQuery, CheckSatellite};

fn query<const D: usize>(x: &SVector<f64, D>, sats: &[SVector<f64, D>]) -> CheckQuery {
    CheckQuery {
        position: x.as_slice().to_vec(),
        satellites: sats.iter().map(|s| CheckSatellite { position: s.as_slice().to_vec(), id: None }).collect(),
        tolerance: None,
        clock_bias: Some(3.0),
    }
}

/// `check(input, expected)`: the verdict, and both criteria agreeing.
fn check<const D: usize>(label: &str, x: &SVector<f64, D>, sats: &[SVector<f64, D>], expected: &str) {
    // Through JSON text, as a client would send it.
    let text = serde_json::to_string(&query(x, sats)).unwrap();
    let decoded: CheckQuery = wire::decode(&text).unwrap();
    let report = riccati_pnt::session::check(&decoded).unwrap();
    assert_eq!(
        report.verdict, expected,
        "{label}: margin {} m, σ_min(M) {:e}",
        report.margin, report.observability_sigma_min
    );
    assert!(
        report.criteria_agree,
        "{label}: criteria disagree (margin {} m, σ_min(M) {:e})",
        report.margin, report.observability_sigma_min
    );
}

#[test]
fn degenerate_layouts_get_their_verdicts() {
    let mut rng = Rng::seed_from(7);
    let x = Vector3::new(3.7, 4.6, 1.2);
    for l in [5, 6, 8, 12] {
        check("equal distance", &x, &layouts::equal_distance(&x, 6.0, l, &mut rng).unwrap(), "ambiguous");
        let axis = Vector3::new(0.2, -0.1, 1.0);
        check("cone", &x, &layouts::cone(&x, &axis, 50.0, 3.0..=9.0, l, &mut rng).unwrap(), "ambiguous");
        check(
            "coplanar",
            &x,
            &layouts::coplanar(&Vector3::new(0.0, 0.0, 2.9), &Vector3::z(), 5.0, l, &mut rng).unwrap(),
            "coplanar",
        );
    }
    check("l = n + 1", &x, &layouts::minimal(&x, 5.0, &mut rng).unwrap(), "insufficient");
    let x2 = Vector2::new(3.7, 4.6);
    check("2-D equal distance", &x2, &layouts::equal_distance(&x2, 6.0, 6, &mut rng).unwrap(), "ambiguous");
    check(
        "2-D collinear",
        &x2,
        &layouts::coplanar(&Vector2::new(0.0, 8.0), &Vector2::y(), 5.0, 6, &mut rng).unwrap(),
        "coplanar",
    );
    check("2-D l = n + 1", &x2, &layouts::minimal(&x2, 5.0, &mut rng).unwrap(), "insufficient");
}

#[test]
fn random_layouts_are_unique_near_field_and_at_gnss_scale() {
    let mut rng = Rng::seed_from(11);
    for trial in 0..50 {
        let x = Vector3::new(rng.uniform_in(0.0, 10.0), rng.uniform_in(0.0, 8.0), rng.uniform_in(0.0, 3.0));
        let l = 5 + trial % 6;
        let sats: Vec<_> = (0..l)
            .map(|_| Vector3::new(rng.uniform_in(-5.0, 15.0), rng.uniform_in(-5.0, 13.0), rng.uniform_in(-2.0, 5.0)))
            .collect();
        check("random room", &x, &sats, "unique");
        let x2 = Vector2::new(x.x, x.y);
        let sats2: Vec<_> = sats.iter().map(|s| Vector2::new(s.x, s.y)).collect();
        check("random 2-D room", &x2, &sats2[..4.max(l - 1)], "unique");
    }
    // The GPS-like constellation over a receiver, at many times.
    let constellation = WalkerConstellation::gps_like();
    let horizon = riccati_pnt::geodesy::LocalHorizon::from_geodetic(&riccati_pnt::geodesy::Geodetic {
        latitude_deg: 45.0,
        longitude_deg: 7.0,
        height_m: 200.0,
    });
    for k in 0..24 {
        let t = k as f64 * 1800.0;
        let sats: Vec<_> = constellation.visible(&horizon, t, 10.0).map(|(_, p, _)| p).collect();
        if sats.len() >= 5 {
            check("GPS-like sky", &horizon.origin_m(), &sats, "unique");
        }
    }
}

#[test]
fn all_satellites_at_one_elevation_are_ambiguous_at_gnss_scale() {
    // A cone with apex at the receiver and vertical axis: one elevation for every satellite.
    let horizon = riccati_pnt::geodesy::LocalHorizon::from_geodetic(&riccati_pnt::geodesy::Geodetic {
        latitude_deg: 35.0,
        longitude_deg: 139.0,
        height_m: 50.0,
    });
    let x = horizon.origin_m();
    let up = horizon.up();
    let mut rng = Rng::seed_from(5);
    let sats = layouts::cone(&x, &up, 60.0, 2.0e7..=2.5e7, 8, &mut rng).unwrap();
    check("one elevation (30°)", &x, &sats, "ambiguous");
}

#[test]
fn malformed_queries_name_the_field() {
    let bad = r#"{"position": [1, 2, 3], "satellites": [{"position": [1, 2]}]}"#;
    let q: CheckQuery = wire::decode(bad).unwrap();
    assert_eq!(riccati_pnt::session::check(&q).unwrap_err().path, "satellites[0].position");
    let err = wire::decode::<CheckQuery>(r#"{"position": [1, 2, 3], "satellites": [{"position": "x"}]}"#).unwrap_err();
    assert_eq!(err.path, "satellites[0].position");
}

/// A session runs the uniqueness test only when the geometry has moved: at 1 Hz a GNSS fix
/// repeats the last report (saying which epoch it describes) for tens of epochs, and a change of
/// satellites brings a fresh one at once.
#[test]
fn a_session_reruns_the_test_only_when_the_geometry_moves() {
    use riccati_pnt::session::Session;
    use riccati_pnt::sim::{ScenarioConfig, generate_3d};
    use riccati_pnt::wire;
    let cfg = ScenarioConfig { duration_s: 119.0, ..ScenarioConfig::default_for("gps-static").unwrap() };
    let mut epochs: Vec<wire::Epoch> = generate_3d("gps-static", &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect();
    let dropped_at = 70;
    for e in epochs.iter_mut().skip(dropped_at) {
        e.satellites.pop();
    }
    let config: wire::SessionConfig = wire::decode(r#"{"model": "clock_bias", "dimension": 3}"#).unwrap();
    let fixes = Session::new(config).unwrap().process_batch(&epochs).unwrap();
    let computed: Vec<f64> =
        fixes.iter().map(|f| f.diagnostics.uniqueness.as_ref().unwrap().computed_t.expect("computed_t")).collect();
    let mut runs = computed.clone();
    runs.dedup();
    eprintln!("uniqueness computed at t = {runs:?}");
    assert_eq!(computed[0], fixes[0].t, "the first fix has its own");
    assert!(computed.iter().zip(&fixes).all(|(c, f)| *c <= f.t), "never a report from the future");
    assert!(runs.len() >= 3 && runs.len() <= 12, "{} runs over 120 epochs at 1 Hz", runs.len());
    assert_eq!(computed[dropped_at], fixes[dropped_at].t, "a change of satellites reruns it at once");
    // The repeated report is the one computed then: equal to a fresh session's at that epoch.
    let last_run = computed[dropped_at - 1];
    let k = fixes.iter().position(|f| f.t == last_run).unwrap();
    assert_eq!(
        fixes[dropped_at - 1].diagnostics.uniqueness,
        fixes[k].diagnostics.uniqueness,
        "the report repeated is the one of t = {last_run}"
    );
}
