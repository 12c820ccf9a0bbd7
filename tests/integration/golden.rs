//! Golden fix streams: every fix of both real stations (from their epochs and from RINEX),
//! every synthetic scenario and every paper scenario, through the session types users run,
//! hashed (FNV-1a 64 of the JSON text of each fix) and compared with `fixtures/golden/fixes.tsv`.
//!
//! It proves that a restructuring changes nothing users see, to the last bit. When a change
//! *means* to change fixes, re-bless and say why in the commit:
//!
//! ```text
//! RICCATI_PNT_BLESS_GOLDEN=1 cargo test --release golden
//! ```
//!
//! To say by how much, dump every fix before and after the change and compare the numbers
//! (`RICCATI_PNT_GOLDEN_DUMP=<file>`: one line per fix, the case's name, a tab, the fix's JSON).

use riccati_pnt::gnss;
use riccati_pnt::session::Session;
use riccati_pnt::sim::paper::{PaperRunConfig, PaperScenario, generate_paper, paper_scenario_names};
use riccati_pnt::sim::{ScenarioConfig, generate_2d, generate_3d, scenario_names};
use riccati_pnt::wire::{self, Epoch, Fix, compact};

use crate::support::fixture;

const GOLDEN: &str = "golden/fixes.tsv";
const BLESS_ENV: &str = "RICCATI_PNT_BLESS_GOLDEN";
const DUMP_ENV: &str = "RICCATI_PNT_GOLDEN_DUMP";

/// FNV-1a, 64 bits: small, stable across platforms and releases, enough to tell streams apart.
fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *hash ^= u64::from(*b);
        *hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
}

fn digest(fixes: &[Fix]) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325;
    for fix in fixes {
        // The satellites' azimuth and elevation are the epoch's geometry seen from the fix, not
        // an estimate (tests/integration/earth_frame.rs checks them): the digest leaves them out.
        let mut fix = fix.clone();
        for r in &mut fix.residuals {
            (r.azimuth_deg, r.elevation_deg) = (None, None);
        }
        fnv1a(&mut hash, serde_json::to_string(&fix).unwrap().as_bytes());
        fnv1a(&mut hash, b"\n");
    }
    hash
}

/// How a case runs its session.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// One session from start to end.
    Continuous,
    /// After every batch, the session is replaced by a fresh one of the same session object
    /// restored from the old one's snapshot (what a restarted service does).
    RestartedEveryBatch,
}

/// The fixes of `epochs` through a session of `config`, in batches of `batch` epochs, up to
/// the first refused batch; the refusal (code and path) is part of the stream.
fn run(config: &str, epochs: &[Epoch], batch: usize, mode: Mode) -> Stream {
    let config: wire::SessionConfig = wire::decode(config).unwrap();
    let mut session = Session::new(config.clone()).unwrap();
    let mut stream = Stream::default();
    for chunk in epochs.chunks(batch) {
        match session.process_batch(chunk) {
            Ok(fixes) => stream.fixes.extend(fixes),
            Err(e) => {
                stream.refusal = Some(format!("{} at {}", e.code(), e.path()));
                break;
            }
        }
        if mode == Mode::RestartedEveryBatch {
            let restored = Session::new(config.clone()).unwrap().restored(&session.snapshot()).unwrap();
            // Every field, every bit (`f64`'s Debug is exact): nothing was left out.
            assert_eq!(format!("{restored:?}"), format!("{session:?}"), "{config:?}");
            session = restored;
        }
    }
    stream
}

/// What a case produced.
#[derive(Default)]
struct Stream {
    fixes: Vec<Fix>,
    refusal: Option<String>,
}

fn station_epochs(dir: &str) -> Vec<Epoch> {
    let text = std::fs::read_to_string(fixture(&format!("real/{dir}/epochs.jsonl"))).unwrap();
    text.lines().map(|l| wire::decode(l).unwrap()).collect()
}

fn rinex_epochs(obs: &str, nav: &str) -> Vec<Epoch> {
    let observations = gnss::Observations::from_path(fixture(obs)).unwrap();
    let navigation = gnss::Navigation::from_path(fixture(nav)).unwrap();
    gnss::reduce(&observations, &navigation, &gnss::ReductionOptions::gps())
        .epochs
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect()
}

fn scenario_epochs(name: &str) -> Vec<Epoch> {
    let mut cfg = ScenarioConfig::default_for(name).unwrap();
    cfg.duration_s = cfg.duration_s.min(300.0);
    match riccati_pnt::sim::dimension_of(name) {
        Some(2) => generate_2d(name, &cfg)
            .unwrap()
            .iter()
            .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
            .collect(),
        _ => generate_3d(name, &cfg)
            .unwrap()
            .iter()
            .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
            .collect(),
    }
}

fn paper_epochs(name: &str) -> Vec<Epoch> {
    let cfg = PaperRunConfig { duration_s: 5.0, rate_hz: 200.0, ..PaperRunConfig::PAPER };
    generate_paper(&PaperScenario::from_name(name).unwrap(), &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_source_epoch(&e.epoch, None))
        .collect()
}

fn session_fixture(name: &str) -> String {
    std::fs::read_to_string(fixture(&format!("sessions/{name}"))).unwrap()
}

/// (case name, fixes) of every case.
fn cases(mode: Mode) -> Vec<(String, Stream)> {
    let default3 = r#"{"model": "clock_bias", "dimension": 3}"#.to_string();
    let default2 = r#"{"model": "clock_bias", "dimension": 2}"#.to_string();
    let pure = r#"{"model": "clock_bias", "dimension": 3, "refinement": {"enabled": false}}"#.to_string();
    let hold = r#"{"model": "clock_bias", "dimension": 3, "tuning": {"form": "hold"}}"#.to_string();
    let excitation =
        r#"{"model": "clock_bias", "dimension": 3, "diagnostics": {"excitation_window_s": 30, "uniqueness_every": 3}}"#
            .to_string();
    let mut out = Vec::new();
    for dir in ["nya1_2024124", "gsi0759_2005092"] {
        let epochs = station_epochs(dir);
        for (label, config) in [
            ("default", default3.clone()),
            ("static", session_fixture("gnss-static.json")),
            ("pure", pure.clone()),
            ("hold", hold.clone()),
        ] {
            out.push((format!("{dir}/epochs/{label}"), run(&config, &epochs, epochs.len(), mode)));
        }
        out.push((format!("{dir}/epochs/default/batches-of-7"), run(&default3, &epochs, 7, mode)));
    }
    let nya1 = rinex_epochs(
        "real/nya1_2024124/NYA100NOR_S_20241240000_01H_30S_MO_first1h.rnx",
        "real/nya1_2024124/NYA100NOR_S_20241240000_01D_GN.rnx",
    );
    out.push(("nya1/rinex/outputs".into(), run(&session_fixture("gnss-nya1-outputs.json"), &nya1, 10, mode)));
    out.push(("nya1/rinex/default".into(), run(&default3, &nya1, nya1.len(), mode)));
    let gsi = rinex_epochs("real/gsi0759_2005092/07590920.05o", "real/gsi0759_2005092/07590920.05n");
    out.push(("0759/rinex/default".into(), run(&default3, &gsi, gsi.len(), mode)));
    for name in scenario_names() {
        let epochs = scenario_epochs(name);
        let configs: Vec<(&str, String)> = match riccati_pnt::sim::dimension_of(name) {
            Some(2) => vec![("default", default2.clone()), ("room-2d", session_fixture("room-2d.json"))],
            _ if name.starts_with("gps") => {
                vec![("default", default3.clone()), ("excitation", excitation.clone()), ("pure", pure.clone())]
            }
            _ => vec![
                ("default", default3.clone()),
                (
                    "local",
                    r#"{"model": "clock_bias", "dimension": 3, "frame": "local", "tuning": {"range_sigma_m": 0.05}}"#
                        .into(),
                ),
                ("paper-room", session_fixture("paper-room.json")),
            ],
        };
        for (label, config) in configs {
            out.push((format!("sim/{name}/{label}"), run(&config, &epochs, 50, mode)));
        }
    }
    let paper_tuning = r#""tuning": {"paper": {"k": 1, "p0": 100, "q": 1.5, "v": 0.1}}"#;
    for name in paper_scenario_names() {
        let epochs = paper_epochs(&name);
        let base = if name.contains("-direction") { "direction" } else { "range" };
        for model in [base.to_string(), format!("{base}_velocity_bias")] {
            let config = format!(
                r#"{{"model": "{model}", "dimension": 3, "initial": {{"position": [4, 6, 12]}}, {paper_tuning}}}"#
            );
            out.push((format!("paper/{name}/{model}"), run(&config, &epochs, 100, mode)));
        }
    }
    out
}

#[test]
fn fixes_are_bit_identical_to_the_golden_streams() {
    let cases = cases(Mode::Continuous);
    every_fix_is_held_compact_and_rendered_back_to_its_text(&cases);
    compare_with_golden(&cases, Mode::Continuous);
}

/// The service's history holds fixes as compact JSON (`wire::compact`): every golden fix renders
/// back to its JSON byte for byte, its JSON (the durable store's copy) reads back to the same
/// compact bytes, and every key it has is in the dictionary (a field added to `wire/fix.rs`
/// without its key in `compact::KEYS` would be held as text: larger, not wrong).
fn every_fix_is_held_compact_and_rendered_back_to_its_text(cases: &[(String, Stream)]) {
    fn keys(value: &serde_json::Value, out: &mut std::collections::BTreeSet<String>) {
        match value {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    out.insert(k.clone());
                    keys(v, out);
                }
            }
            serde_json::Value::Array(items) => items.iter().for_each(|v| keys(v, out)),
            _ => {}
        }
    }
    let (mut seen, mut json_bytes, mut compact_bytes) = (std::collections::BTreeSet::new(), 0, 0);
    for (name, stream) in cases {
        for fix in &stream.fixes {
            let text = serde_json::to_string(fix).unwrap();
            let compact = compact::encode(fix).unwrap();
            assert_eq!(compact::render(&compact).unwrap(), text, "{name}: the fix at t = {}", fix.t);
            assert_eq!(compact::from_json(&text), compact, "{name}: the fix at t = {}", fix.t);
            keys(&serde_json::from_str(&text).unwrap(), &mut seen);
            (json_bytes, compact_bytes) = (json_bytes + text.len(), compact_bytes + compact.len());
        }
    }
    let missing: Vec<&String> = seen.iter().filter(|k| !compact::KEYS.contains(&k.as_str())).collect();
    assert!(missing.is_empty(), "keys of fixes missing from wire::compact::KEYS: {missing:?}");
    assert!(compact_bytes * 5 < json_bytes * 3, "compact {compact_bytes} B against {json_bytes} B of JSON");
}

/// A session restored from its snapshot is the session that was snapshotted: every model, every
/// scenario and both stations, restarted after every batch, give the golden streams.
#[test]
fn sessions_restarted_from_snapshots_after_every_batch_give_the_golden_streams() {
    if std::env::var_os(BLESS_ENV).is_none() {
        compare_with_golden(&cases(Mode::RestartedEveryBatch), Mode::RestartedEveryBatch);
    }
}

fn compare_with_golden(cases: &[(String, Stream)], mode: Mode) {
    if let Some(path) = std::env::var_os(DUMP_ENV).filter(|_| mode == Mode::Continuous) {
        let lines: Vec<String> = cases
            .iter()
            .flat_map(|(name, s)| s.fixes.iter().map(move |f| format!("{name}\t{}", serde_json::to_string(f).unwrap())))
            .collect();
        std::fs::write(path, lines.join("\n") + "\n").unwrap();
    }
    let computed: Vec<String> = cases
        .iter()
        .map(|(name, s)| {
            let refusal = s.refusal.as_deref().unwrap_or("-");
            format!("{name}\t{}\t{:016x}\t{refusal}", s.fixes.len(), digest(&s.fixes))
        })
        .collect();
    let path = fixture(GOLDEN);
    if std::env::var_os(BLESS_ENV).is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, computed.join("\n") + "\n").unwrap();
        return;
    }
    let golden =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e} (bless with {BLESS_ENV}=1)", path.display()));
    let golden: Vec<&str> = golden.lines().collect();
    let differing: Vec<String> =
        computed.iter().filter(|line| !golden.contains(&line.as_str())).map(|line| format!("  now {line}")).collect();
    assert!(
        differing.is_empty() && golden.len() == computed.len(),
        "fix streams differ from {} ({} golden lines, {} computed):\n{}",
        path.display(),
        golden.len(),
        computed.len(),
        differing.join("\n")
    );
}
