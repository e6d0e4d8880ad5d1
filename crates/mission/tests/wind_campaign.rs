//! The documented wind campaign (issue 18, `docs/wind.md`): the paper-like scenario with
//! paper-like drones (Vmax 20 m/s) in a 9 m/s wind with a 2 m/s gust, the wind-aware
//! against the wind-blind command centre, paired over the same seeds (the truth's draws
//! do not depend on the commands, so both fly through the same target, wind and noise).
//!
//! `cargo test -p mission --test wind_campaign -- --ignored --nocapture`
//! (`WIND_CAMPAIGN_RUNS`, default 40, missions per arm).
#![allow(clippy::unwrap_used)] // tests

use mission::{Metrics, MonteCarlo, Scenario, Spread, monte_carlo};

const WIND: &str = "\n[wind]\nvelocity = [-5.4, 7.2]\ngust_std = 2.0\ngust_time = 10.0\n";

/// The campaign's scenario: the embedded paper-like one, Vmax 20, the 9 m/s gusty wind.
pub fn campaign_scenario(aware: bool) -> Scenario {
    let text = include_str!("../src/default_scenario.toml").replace("vmax = 30.0", "vmax = 20.0");
    let mut s = Scenario::from_toml("campaign.toml", &format!("{text}{WIND}")).unwrap();
    s.wind_aware = aware;
    s
}

fn paired(a: &MonteCarlo, b: &MonteCarlo, f: impl Fn(&Metrics) -> f64) -> Spread {
    let d: Vec<f64> = a
        .runs
        .iter()
        .zip(&b.runs)
        .map(|(x, y)| f(x) - f(y))
        .collect();
    Spread::of(&d)
}

#[test]
#[ignore = "campaign: 2 x 40 closed-loop missions, about a minute"]
fn wind_campaign_aware_against_blind() {
    let runs = std::env::var("WIND_CAMPAIGN_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(40);
    let aware = monte_carlo(&campaign_scenario(true), runs, &|| {}).unwrap();
    let blind = monte_carlo(&campaign_scenario(false), runs, &|| {}).unwrap();
    let u = |m: &Metrics| m.utility;
    let hit = |m: &Metrics| f64::from(u8::from(m.first_rendezvous.is_some()));
    let (ua, ub) = (
        aware.spread(|m| Some(m.utility)),
        blind.spread(|m| Some(m.utility)),
    );
    let (ha, hb) = (
        aware.spread(|m| Some(hit(m))),
        blind.spread(|m| Some(hit(m))),
    );
    let du = paired(&aware, &blind, u);
    let dh = paired(&aware, &blind, hit);
    let fa = aware.spread(|m| m.first_rendezvous);
    let fb = blind.spread(|m| m.first_rendezvous);
    println!(
        "| seeds {}..{} | aware | blind | aware - blind (paired) |",
        aware.seed,
        aware.seed + runs as u64 - 1
    );
    println!("|---|---|---|---|");
    println!(
        "| mission utility | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} |",
        ua.mean,
        ua.std_error(),
        ub.mean,
        ub.std_error(),
        du.mean,
        du.std_error()
    );
    println!(
        "| rendezvous rate | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} |",
        ha.mean,
        ha.std_error(),
        hb.mean,
        hb.std_error(),
        dh.mean,
        dh.std_error()
    );
    println!(
        "| first rendezvous (s, when met) | {:.2} ± {:.2} (n = {}) | {:.2} ± {:.2} (n = {}) | |",
        fa.mean,
        fa.std_error(),
        fa.count,
        fb.mean,
        fb.std_error(),
        fb.count
    );
    // The documented claim: the wind-aware centre's mission utility beats the blind one's
    // by more than 4 paired standard errors (documented 9.15 +- 0.50, z about 18, so the
    // check has ample power), and it meets the target no less often.
    let beats = |d: &Spread| d.mean > 4.0 * d.std_error();
    assert!(
        beats(&du),
        "aware - blind {} +- {}",
        du.mean,
        du.std_error()
    );
    assert!(dh.mean >= 0.0, "rendezvous rate aware - blind {}", dh.mean);
    // Negative control: a centre that ignores the wind on both arms gains nothing, and the
    // same check rejects it.
    assert!(!beats(&paired(&blind, &blind, u)));
}
