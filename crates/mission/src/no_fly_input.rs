//! The `[[airspace.no_fly]]` tables of a scenario (DESIGN.md, "Airspace in a scenario"):
//! named simple polygons no planned path may enter.

use nalgebra::Vector2;
use planner::{NoFlyZone, NoFlyZones};
use serde::Deserialize;
use toml::Spanned;

use crate::error::{Error, Result};
use crate::toml_input::{self, Doc};

/// One `[[airspace.no_fly]]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct NoFlySection {
    name: Spanned<String>,
    polygon: Spanned<Vec<Vec<f64>>>,
}

/// The no-fly zones of a scenario (none without `[airspace]`), checked: each polygon
/// simple with at least 3 distinct vertices and an area, names distinct, and no drone
/// starting (its mean position) inside a zone.
///
/// `drones` holds each drone's name, start position and the location of its
/// `position` field.
pub(crate) fn no_fly_zones(
    doc: &Doc,
    section: Option<&crate::airspace_input::AirspaceSection>,
    drones: &[(String, Vector2<f64>, crate::error::Location)],
) -> Result<NoFlyZones> {
    let Some(tables) = section.and_then(|s| s.no_fly.as_ref()) else {
        return Ok(NoFlyZones::new());
    };
    let mut zones = Vec::with_capacity(tables.get_ref().len());
    for (k, z) in tables.get_ref().iter().enumerate() {
        let field = |f: &str| toml_input::indexed("airspace.no_fly", k, f);
        let name = z.name.get_ref().trim().to_owned();
        if name.is_empty() {
            return Err(Error::input(
                doc.loc(z.name.span(), &field("name")),
                "a no-fly zone needs a non-empty name",
            ));
        }
        if zones.iter().any(|o: &NoFlyZone| o.name() == name) {
            return Err(Error::input(
                doc.loc(z.name.span(), &field("name")),
                format!("a second no-fly zone named '{name}' (names must be distinct)"),
            ));
        }
        let at = doc.loc(z.polygon.span(), &field("polygon"));
        let mut vertices = Vec::with_capacity(z.polygon.get_ref().len());
        for (j, v) in z.polygon.get_ref().iter().enumerate() {
            if v.len() != 2 {
                return Err(Error::input(
                    at,
                    format!(
                        "vertex {j} has {} coordinates, expected [x, y] in metres",
                        v.len()
                    ),
                ));
            }
            vertices.push([v[0], v[1]]);
        }
        let zone = NoFlyZone::new(name.clone(), &vertices).map_err(|e| match e {
            planner::Error::InvalidZone { defect, .. } => Error::input(
                at.clone(),
                format!("no-fly zone '{name}' is not a simple polygon: {defect}"),
            ),
            other => Error::input(at.clone(), other.to_string()),
        })?;
        zones.push(zone);
    }
    let zones = NoFlyZones::from_zones(zones)
        .map_err(|e| Error::input(doc.loc(tables.span(), "airspace.no_fly"), e.to_string()))?;
    for (name, p, loc) in drones {
        if let Some(z) = zones.zone_containing(p) {
            return Err(Error::input(
                loc.clone(),
                format!(
                    "drone '{name}' starts inside no-fly zone '{}'",
                    zones.zones()[z].name()
                ),
            ));
        }
    }
    Ok(zones)
}
