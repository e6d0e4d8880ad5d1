//! The `[airspace]` section of a scenario (DESIGN.md, "Airspace in a scenario"): the
//! separation between drones here, the `[[airspace.no_fly]]` zones in
//! [`crate::no_fly_input`].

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
    /// The `[[airspace.no_fly]]` tables, checked by [`crate::no_fly_input::no_fly_zones`].
    pub(crate) no_fly: Option<Spanned<Vec<crate::no_fly_input::NoFlySection>>>,
}

/// The airspace of a scenario besides its no-fly zones ([`crate::Scenario::no_fly`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AirspaceSpec {
    /// The separation between any two drones at every instant of their planned paths,
    /// metres (`[airspace] separation`); `None`: drones may pass through each other (the
    /// paper's case).
    pub separation: Option<f64>,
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
    Ok(AirspaceSpec { separation })
}
