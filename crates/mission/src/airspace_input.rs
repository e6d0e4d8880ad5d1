//! The `[airspace]` section of a scenario (DESIGN.md, "Airspace in a scenario"): the
//! separation between drones, and the `[[airspace.no_fly]]` zones (kept as written here
//! and parsed by the zone code).

use serde::Deserialize;
use toml::Spanned;

use crate::error::{Error, Result, num};
use crate::scenario::DroneSpec;
use crate::toml_input::{self, Doc};

/// The `[airspace]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AirspaceSection {
    separation: Option<Spanned<f64>>,
    no_fly: Option<Vec<Spanned<toml::Table>>>,
}

/// One `[[airspace.no_fly]]` table as written (its keys, `name` and `polygon`, are
/// parsed and checked by the zone code), with the line of the table in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct RawZone {
    /// The table's keys and values.
    pub table: toml::Table,
    /// The 1-based line of the table's header `[[airspace.no_fly]]`.
    pub line: usize,
    /// Its index among the `[[airspace.no_fly]]` tables.
    pub index: usize,
}

/// The airspace of a scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AirspaceSpec {
    /// The separation between any two drones at every instant of their planned paths,
    /// metres (`[airspace] separation`); `None`: drones may pass through each other (the
    /// paper's case).
    pub separation: Option<f64>,
    /// The `[[airspace.no_fly]]` tables, raw: parsed by the zone code.
    pub no_fly: Vec<RawZone>,
}

/// Validates the `[airspace]` section against the drones: a separation must be finite
/// and `>= 0` metres, and no two drones may start closer than it.
pub(crate) fn airspace_spec(
    doc: &Doc,
    section: &AirspaceSection,
    drones: &[DroneSpec],
) -> Result<AirspaceSpec> {
    let separation = match &section.separation {
        None => None,
        Some(s) => {
            let sep = toml_input::non_negative(doc, s, "airspace.separation", "metres")?;
            for (i, a) in drones.iter().enumerate() {
                for b in &drones[i + 1..] {
                    let d = ((a.start.mean[0] - b.start.mean[0]).powi(2)
                        + (a.start.mean[1] - b.start.mean[1]).powi(2))
                    .sqrt();
                    if d < sep {
                        return Err(Error::input(
                            doc.loc(s.span(), "airspace.separation"),
                            format!(
                                "{} m: drones `{}` and `{}` start {} m apart, closer than the \
                                 separation",
                                num(sep),
                                a.name,
                                b.name,
                                num(d)
                            ),
                        ));
                    }
                }
            }
            Some(sep)
        }
    };
    let no_fly = section
        .no_fly
        .iter()
        .flatten()
        .enumerate()
        .map(|(index, t)| RawZone {
            table: t.get_ref().clone(),
            line: doc.line_of(t.span().start),
            index,
        })
        .collect();
    Ok(AirspaceSpec { separation, no_fly })
}
