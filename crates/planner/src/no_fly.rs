//! No-fly zones: simple polygons (convex or not, either orientation) that no planned
//! path may enter at any instant, and the exact test of a drone's continuous-time path
//! against them.
//!
//! * [`Polygon`]: validated at construction (at least 3 distinct vertices, non-zero
//!   area, no self-intersection); the closed region it bounds is the forbidden set.
//! * [`NoFlyZone`] (a name and a polygon) and [`NoFlyZones`] (a set of them), given to a
//!   problem with [`crate::Problem::with_no_fly`].
//! * [`NoFlyZones::path_violation`]: the first interval of a drone's noise-free path that
//!   touches a zone, decided exactly between the samples, not only at them.
//!
//! Zones are planar: in three dimensions a zone is the vertical prism over its polygon
//! (the first two coordinates are tested).
//!
//! # Math
//!
//! Over one interval the command `u` is constant and per axis `dv/dt = -g v + u`, so
//! (the exact discretisation of paper eq. 8, at any `t` in `[0, D]`)
//!
//! ```text
//! v(t) = v_0 + φ(t) (u - g v_0),      p(t) = p_0 + φ(t) v_0 + ψ(t) u
//! φ(t) = (1 - e^{-g t}) / g,          ψ(t) = (t - φ(t)) / g        (φ = t, ψ = t²/2 at g = 0)
//! ```
//!
//! For an edge from `a` to `b` with normal `n`, the signed distance (times `|b - a|`)
//! `f(t) = n·(p(t) - a)` has `f'(t) = n·v(t)`, affine in the increasing `φ(t)`: `f'` is
//! monotone, `f` convex or concave, and `f` has at most two zeros on `[0, D]`, one on
//! each side of the zero of `f'` (known in closed form, `t* = -ln(1 - g φ*)/g`). Each
//! zero is bracketed by a sign change and located by bisection to rounding; the path
//! touches the edge when the zero's projection onto the edge lies in it. The path
//! touches the closed polygon iff its start lies in it or it touches an edge (the path
//! is connected). The same monotonicity gives each coordinate's exact range over the
//! interval, a bounding box that skips the zones far from the path.
//!
//! # References
//!
//! J. O'Rourke, *Computational Geometry in C*, 2nd ed., 1998, §1.5 and §7.4 (segment
//! intersection from orientation tests, point in polygon by crossing number); paper
//! eq. 8 (the drone model).

use nalgebra::{SVector, Vector2};
use swarm_dyn::{Command, DroneModel};

use crate::error::{Error, Result};

/// What is wrong with a polygon.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PolygonDefect {
    /// Fewer than 3 vertices (after dropping a closing vertex equal to the first).
    TooFewVertices {
        /// The number of vertices given.
        found: usize,
    },
    /// A coordinate is NaN or infinite.
    NonFinite {
        /// The vertex (0-based).
        vertex: usize,
    },
    /// Two vertices coincide (a polygon through the same point twice is not simple).
    RepeatedVertex {
        /// The first of the two (0-based).
        first: usize,
        /// The second.
        second: usize,
    },
    /// The vertices enclose no area (all on one line).
    ZeroArea,
    /// Two edges intersect (edge `k` runs from vertex `k` to vertex `k + 1`), or two
    /// consecutive edges fold back onto each other.
    SelfIntersecting {
        /// The first edge (0-based).
        first: usize,
        /// The second edge.
        second: usize,
    },
}

impl core::fmt::Display for PolygonDefect {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::TooFewVertices { found } => {
                write!(f, "{found} vertices (at least 3 distinct are needed)")
            }
            Self::NonFinite { vertex } => write!(f, "vertex {vertex} is not finite"),
            Self::RepeatedVertex { first, second } => {
                write!(f, "vertices {first} and {second} coincide")
            }
            Self::ZeroArea => write!(f, "the vertices enclose no area (collinear)"),
            Self::SelfIntersecting { first, second } => write!(
                f,
                "edges {first} and {second} intersect (the polygon is not simple)"
            ),
        }
    }
}

/// `(b - a) × (c - a)`: positive when `a, b, c` turn counter-clockwise. Exact for
/// coordinates that are small integers (or multiples of a common power of 2).
#[inline]
fn orient(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Whether `p`, known to be collinear with `a` and `b`, lies on the closed segment.
#[inline]
fn within_box(a: &Vector2<f64>, b: &Vector2<f64>, p: &Vector2<f64>) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Whether the closed segments `[a, b]` and `[c, d]` have a point in common (touching
/// and collinear overlap included), from the signs of four orientation tests.
///
/// # References
///
/// O'Rourke 1998, §1.5 (`Intersect` with the `Between` test for collinear points).
pub fn segments_intersect(
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    c: &Vector2<f64>,
    d: &Vector2<f64>,
) -> bool {
    let (o1, o2) = (orient(a, b, c), orient(a, b, d));
    let (o3, o4) = (orient(c, d, a), orient(c, d, b));
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && within_box(a, b, c))
        || (o2 == 0.0 && within_box(a, b, d))
        || (o3 == 0.0 && within_box(c, d, a))
        || (o4 == 0.0 && within_box(c, d, b))
}

/// A simple polygon in the plane (metres), convex or not, in either orientation; the
/// closed region it bounds.
///
/// Built only by [`Polygon::new`], which checks it.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    vertices: Vec<Vector2<f64>>,
    min: Vector2<f64>,
    max: Vector2<f64>,
    signed_area: f64,
}

impl Polygon {
    /// The polygon through `vertices` in order (the last joined to the first; a closing
    /// vertex equal to the first is dropped).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidZone`] (with an empty name) for fewer than 3 vertices, a
    /// non-finite coordinate, two coinciding vertices, zero area, or two intersecting
    /// edges (touching included, and consecutive edges folding back).
    ///
    /// # Formula
    ///
    /// Area by the shoelace formula `A = ½ Σ_k (x_k y_{k+1} - x_{k+1} y_k)`; simplicity
    /// by the O(n²) test of every pair of edges ([`segments_intersect`]).
    pub fn new(vertices: &[[f64; 2]]) -> Result<Self> {
        Self::check(vertices).map_err(|defect| Error::InvalidZone {
            zone: String::new(),
            defect,
        })
    }

    fn check(vertices: &[[f64; 2]]) -> core::result::Result<Self, PolygonDefect> {
        if let Some(vertex) = vertices
            .iter()
            .position(|v| !(v[0].is_finite() && v[1].is_finite()))
        {
            return Err(PolygonDefect::NonFinite { vertex });
        }
        let mut v: Vec<Vector2<f64>> = vertices.iter().map(|p| Vector2::new(p[0], p[1])).collect();
        if v.len() > 3 && v.first() == v.last() {
            v.pop();
        }
        let n = v.len();
        if n < 3 {
            return Err(PolygonDefect::TooFewVertices { found: n });
        }
        for first in 0..n {
            for second in first + 1..n {
                if v[first] == v[second] {
                    return Err(PolygonDefect::RepeatedVertex { first, second });
                }
            }
        }
        let signed_area = 0.5
            * (0..n)
                .map(|k| {
                    let (p, q) = (&v[k], &v[(k + 1) % n]);
                    p.x * q.y - q.x * p.y
                })
                .sum::<f64>();
        let (mut min, mut max) = (v[0], v[0]);
        for p in &v {
            min = min.inf(p);
            max = max.sup(p);
        }
        let scale = (max - min).norm_squared();
        if signed_area.abs() <= 1e-12 * scale {
            return Err(PolygonDefect::ZeroArea);
        }
        for i in 0..n {
            let (a, b) = (&v[i], &v[(i + 1) % n]);
            for j in i + 1..n {
                let (c, d) = (&v[j], &v[(j + 1) % n]);
                let bad = if j == i + 1 {
                    // Consecutive edges a-b, b-d share b: they fold back iff d lies on
                    // a-b or a on b-d (collinear, pointing back).
                    orient(a, b, d) == 0.0 && (within_box(a, b, d) || within_box(b, d, a))
                } else if i == 0 && j == n - 1 {
                    // The closing edge c-a and a-b share a.
                    orient(c, a, b) == 0.0 && (within_box(c, a, b) || within_box(a, b, c))
                } else {
                    segments_intersect(a, b, c, d)
                };
                if bad {
                    return Err(PolygonDefect::SelfIntersecting {
                        first: i,
                        second: j,
                    });
                }
            }
        }
        Ok(Self {
            vertices: v,
            min,
            max,
            signed_area,
        })
    }

    /// The vertices, in the order given.
    pub fn vertices(&self) -> &[Vector2<f64>] {
        &self.vertices
    }

    /// The area (m², positive).
    pub fn area(&self) -> f64 {
        self.signed_area.abs()
    }

    /// Whether the vertices run counter-clockwise.
    pub fn is_counter_clockwise(&self) -> bool {
        self.signed_area > 0.0
    }

    /// The bounding box `(min, max)`.
    pub fn bounding_box(&self) -> (Vector2<f64>, Vector2<f64>) {
        (self.min, self.max)
    }

    /// Edge `k`: from vertex `k` to vertex `k + 1` (mod n).
    fn edges(&self) -> impl Iterator<Item = (&Vector2<f64>, &Vector2<f64>)> {
        let n = self.vertices.len();
        (0..n).map(move |k| (&self.vertices[k], &self.vertices[(k + 1) % n]))
    }

    /// Whether `p` lies in the closed region (interior or boundary).
    ///
    /// # Formula
    ///
    /// On an edge (an exact orientation test and a box test), or inside by the crossing
    /// number of the ray towards `+x` (half-open rule on the vertices' `y`).
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        if p.x < self.min.x || p.x > self.max.x || p.y < self.min.y || p.y > self.max.y {
            return false;
        }
        let mut inside = false;
        for (a, b) in self.edges() {
            if orient(a, b, p) == 0.0 && within_box(a, b, p) {
                return true;
            }
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if x > p.x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// The vertices pushed outward by `margin` metres along their bisectors (by
    /// `margin / sin(θ/2)` at an interior angle `θ`, capped at `4 margin`), the way
    /// points of a path that goes around the polygon. Reflex vertices (where a path
    /// cannot turn around the polygon) are left out.
    pub fn outward_corners(&self, margin: f64) -> Vec<Vector2<f64>> {
        let n = self.vertices.len();
        let sign = if self.is_counter_clockwise() {
            1.0
        } else {
            -1.0
        };
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let (prev, here, next) = (
                &self.vertices[(k + n - 1) % n],
                &self.vertices[k],
                &self.vertices[(k + 1) % n],
            );
            // Convex in the polygon's own orientation.
            if sign * orient(prev, here, next) <= 0.0 {
                continue;
            }
            let (e1, e2) = ((here - prev).normalize(), (next - here).normalize());
            // Outward normals of the two edges (to the right of a counter-clockwise edge).
            let n1 = Vector2::new(e1.y, -e1.x) * sign;
            let n2 = Vector2::new(e2.y, -e2.x) * sign;
            let bisector = n1 + n2;
            let len = bisector.norm();
            if len <= 1e-12 {
                continue;
            }
            let dir = bisector / len;
            // dir · n1 = cos of the half turn: offset so that both edges are `margin` away.
            let c = dir.dot(&n1).max(0.25);
            out.push(here + dir * (margin / c));
        }
        out
    }
}

/// A named no-fly zone.
#[derive(Debug, Clone, PartialEq)]
pub struct NoFlyZone {
    name: String,
    polygon: Polygon,
}

impl NoFlyZone {
    /// The zone `name` bounded by the polygon through `vertices`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidZone`] naming the zone, as [`Polygon::new`].
    pub fn new(name: impl Into<String>, vertices: &[[f64; 2]]) -> Result<Self> {
        let name = name.into();
        let polygon = Polygon::check(vertices).map_err(|defect| Error::InvalidZone {
            zone: name.clone(),
            defect,
        })?;
        Ok(Self { name, polygon })
    }

    /// The zone's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The zone's polygon.
    pub fn polygon(&self) -> &Polygon {
        &self.polygon
    }
}

/// Where a path first touches a zone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Violation {
    /// The zone (index into the set).
    pub zone: usize,
    /// The interval (0-based: from step `k` to `k + 1` of the path given).
    pub interval: usize,
}

/// How far outside a zone's boundary [`NoFlyZones::recovered_state`] puts a drone whose
/// estimate fell inside the zone, metres.
pub const RECOVERY_MARGIN: f64 = 1.0;

/// A set of no-fly zones (possibly empty: open airspace).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NoFlyZones {
    zones: Vec<NoFlyZone>,
}

/// One interval of a drone's noise-free path in the plane: start position and velocity,
/// the command, the viscosity and the length.
#[derive(Debug, Clone, Copy)]
struct Arc {
    p0: Vector2<f64>,
    v0: Vector2<f64>,
    u: Vector2<f64>,
    g: f64,
    dt: f64,
}

impl Arc {
    /// `(φ(t), ψ(t))`, with the series of `ψ` for small `g t` (no cancellation).
    #[inline]
    fn weights(&self, t: f64) -> (f64, f64) {
        let x = self.g * t;
        if x == 0.0 {
            return (t, 0.5 * t * t);
        }
        let phi = -(-x).exp_m1() / self.g;
        let psi = if x < 1e-3 {
            // t²/2 - g t³/6 + g² t⁴/24 - g³ t⁵/120: the next term is below 1e-15 relative.
            t * t * (0.5 - x / 6.0 + x * x / 24.0 - x * x * x / 120.0)
        } else {
            (t - phi) / self.g
        };
        (phi, psi)
    }

    #[inline]
    fn position(&self, t: f64) -> Vector2<f64> {
        let (phi, psi) = self.weights(t);
        self.p0 + self.v0 * phi + self.u * psi
    }

    /// The time in `(0, dt)` at which `w · v(t) = 0`, if any (`w · v` is monotone).
    #[inline]
    fn turning_time(&self, w: &Vector2<f64>) -> Option<f64> {
        let (a, b) = (w.dot(&self.v0), w.dot(&(self.u - self.v0 * self.g)));
        if b == 0.0 {
            return None;
        }
        let phi = -a / b;
        let (phi_end, _) = self.weights(self.dt);
        if !(phi > 0.0 && phi < phi_end) {
            return None;
        }
        let t = if self.g == 0.0 {
            phi
        } else {
            -(-self.g * phi).ln_1p() / self.g
        };
        (t > 0.0 && t < self.dt).then_some(t)
    }

    /// The exact range of `w · p(t)` over the interval.
    fn range(&self, w: &Vector2<f64>) -> (f64, f64) {
        let (a, b) = (w.dot(&self.p0), w.dot(&self.position(self.dt)));
        let (mut lo, mut hi) = (a.min(b), a.max(b));
        if let Some(t) = self.turning_time(w) {
            let c = w.dot(&self.position(t));
            lo = lo.min(c);
            hi = hi.max(c);
        }
        (lo, hi)
    }

    /// Whether the arc touches the closed segment `[a, b]`; `shortcut = Some(1.0)`:
    /// decide a bisection early by the certified bracket of the crossing's edge
    /// parameter (`None`: the plain bisection to rounding; the two agree, `tests`; the
    /// factor scales the bracket's curvature term, for the tests' negative control).
    fn touches_segment(&self, a: &Vector2<f64>, b: &Vector2<f64>, shortcut: Option<f64>) -> bool {
        let e = b - a;
        let n = Vector2::new(-e.y, e.x);
        let f = |t: f64| n.dot(&(self.position(t) - a));
        let on_segment = |t: f64| {
            let s = e.dot(&(self.position(t) - a)) / e.norm_squared();
            (-1e-12..=1.0 + 1e-12).contains(&s)
        };
        let mut cuts = [0.0, self.dt, self.dt];
        if let Some(t) = self.turning_time(&n) {
            cuts[1] = t;
        }
        let pieces = if cuts[1] < self.dt { 2 } else { 1 };
        for k in 0..pieces {
            let (mut lo, mut hi) = (cuts[k], cuts[k + 1]);
            let (flo, fhi) = (f(lo), f(hi));
            if flo == 0.0 && fhi == 0.0 {
                // f ≡ 0 on the piece (monotone between two zeros): the arc runs along the
                // edge's line; it touches the segment iff its range along e meets [0, |e|²].
                let sub = Arc {
                    p0: self.position(lo),
                    v0: self.v0 + (self.u - self.v0 * self.g) * self.weights(lo).0,
                    dt: hi - lo,
                    ..*self
                };
                let (rlo, rhi) = sub.range(&e);
                let (s0, s1) = (e.dot(a), e.dot(b));
                if rhi >= s0 && rlo <= s1 {
                    return true;
                }
                continue;
            }
            if flo == 0.0 {
                if on_segment(lo) {
                    return true;
                }
                continue;
            }
            if fhi == 0.0 {
                if on_segment(hi) {
                    return true;
                }
                continue;
            }
            if (flo > 0.0) == (fhi > 0.0) {
                continue;
            }
            // Bisection on a monotone piece with a sign change: to rounding. The crossing
            // lies in [lo, hi]; its parameter along the edge is bracketed by the end
            // values and the curvature along e (`|s''| <= |e · (u - g v0)| / |e|²`, the
            // interpolation bound `w²/8` of `hull_box`), which decides most pieces
            // after a few halvings: inside (0, 1) a touch, outside the exact check's
            // tolerance none. Undecided brackets are halved to rounding as before.
            let up = fhi > 0.0;
            let ee = e.norm_squared();
            let bend =
                shortcut.unwrap_or(1.0) * e.dot(&(self.u - self.v0 * self.g)).abs() / (8.0 * ee);
            let s_at = |t: f64| e.dot(&(self.position(t) - a)) / ee;
            let (mut slo, mut shi) = (s_at(lo), s_at(hi));
            let decide = |w: f64, slo: f64, shi: f64| {
                let pad = bend * w * w + SEGMENT_SLACK * (1.0 + slo.abs().max(shi.abs()));
                let (smin, smax) = (slo.min(shi) - pad, slo.max(shi) + pad);
                if smin > 0.0 && smax < 1.0 {
                    Some(true)
                } else if smax < -1e-12 || smin > 1.0 + 1e-12 {
                    Some(false)
                } else {
                    None
                }
            };
            let mut decided = None;
            for _ in 0..80 {
                let w = hi - lo;
                // Without the shortcut: the plain bisection (the tests' reference).
                if let Some(d) = decide(w, slo, shi).filter(|_| shortcut.is_some()) {
                    decided = Some(d);
                    break;
                }
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                let pm = self.position(mid) - a;
                let fm = n.dot(&pm);
                if fm == 0.0 {
                    lo = mid;
                    hi = mid;
                    break;
                }
                if (fm > 0.0) == up {
                    hi = mid;
                    shi = e.dot(&pm) / ee;
                } else {
                    lo = mid;
                    slo = e.dot(&pm) / ee;
                }
            }
            match decided {
                Some(true) => return true,
                Some(false) => continue,
                None => {}
            }
            if on_segment(lo) || on_segment(hi) {
                return true;
            }
        }
        false
    }

    /// A certified box around the arc from its end points and its curvature: one `exp`
    /// instead of the exact ranges' four or more, `(min, max)`.
    ///
    /// # Math
    ///
    /// Per axis `c`, `p_c'' = a_c(t) = e^{-g t} (u_c - g v0_c)`, so `|p_c''| <= M_c =
    /// |u_c - g v0_c|` (`g >= 0`), and the interpolation error against the chord `ℓ_c`
    /// through `p_c(0)` and `p_c(dt)` is `|p_c(t) - ℓ_c(t)| <= M_c dt² / 8` (the
    /// Green's function bound of `crate::separation`). `ℓ_c` lies between its end
    /// values, so `p_c(t)` lies in `[min - M_c dt²/8, max + M_c dt²/8]` of them; the box
    /// is widened by a rounding margin of `1e-9 (1 + |p|)`.
    #[inline]
    fn hull_box(&self) -> (Vector2<f64>, Vector2<f64>) {
        let p1 = self.position(self.dt);
        let a = self.u - self.v0 * self.g;
        let w = self.dt * self.dt / 8.0;
        let scale = 1.0 + self.p0.amax().max(p1.amax());
        let margin = HULL_MARGIN * scale;
        let r = Vector2::new(a.x.abs() * w + margin, a.y.abs() * w + margin);
        (self.p0.inf(&p1) - r, self.p0.sup(&p1) + r)
    }

    /// Whether the arc touches the closed polygon: the exact check ([`Arc::touches_exact`])
    /// behind two certified filters that decide the common cases cheaply.
    ///
    /// 1. The arc's curvature box ([`Arc::hull_box`]) misses the polygon's bounding box:
    ///    no touch, with no exact range computed.
    /// 2. Edges whose bounding box (widened by the exact check's own tolerance on the
    ///    segment parameter, `1e-12 |e|`, and a rounding margin) the arc's exact box
    ///    misses are not examined: the arc cannot touch them.
    ///
    /// Both only skip a case the exact check decides as "no touch" (up to its rounding);
    /// `tests::filtered_touches_agrees_with_the_exact_check` compares the two on random
    /// arcs and polygons.
    #[inline]
    fn touches(&self, polygon: &Polygon) -> bool {
        let (min, max) = polygon.bounding_box();
        let (lo, hi) = self.hull_box();
        if hi.x < min.x || lo.x > max.x || hi.y < min.y || lo.y > max.y {
            return false;
        }
        let (xlo, xhi) = self.range(&Vector2::x());
        let (ylo, yhi) = self.range(&Vector2::y());
        if xhi < min.x || xlo > max.x || yhi < min.y || ylo > max.y {
            return false;
        }
        if polygon.contains(&self.p0) {
            return true;
        }
        let scale = 1.0 + self.p0.amax();
        let margin = HULL_MARGIN * scale;
        let (lo, hi) = (
            Vector2::new(xlo - margin, ylo - margin),
            Vector2::new(xhi + margin, yhi + margin),
        );
        polygon.edges().any(|(a, b)| {
            let slack = SEGMENT_SLACK * (b - a).amax();
            let (elo, ehi) = (a.inf(b).add_scalar(-slack), a.sup(b).add_scalar(slack));
            let apart = hi.x < elo.x || lo.x > ehi.x || hi.y < elo.y || lo.y > ehi.y;
            !apart && self.touches_segment(a, b, Some(1.0))
        })
    }

    /// The exact check of [`Arc::touches`] without its filters: the exact ranges against
    /// the polygon's bounding box, then the start inside, then every edge.
    #[cfg(test)]
    fn touches_exact(&self, polygon: &Polygon) -> bool {
        let (xlo, xhi) = self.range(&Vector2::x());
        let (ylo, yhi) = self.range(&Vector2::y());
        let (min, max) = polygon.bounding_box();
        if xhi < min.x || xlo > max.x || yhi < min.y || ylo > max.y {
            return false;
        }
        polygon.contains(&self.p0)
            || polygon
                .edges()
                .any(|(a, b)| self.touches_segment(a, b, None))
    }
}

/// The rounding margin of the arc filters, relative to the coordinates: far above the
/// closed forms' rounding (a few ulps of `|p|`), far below any distance that matters.
const HULL_MARGIN: f64 = 1e-9;

/// The widening of an edge's box by the exact check's tolerance on the segment
/// parameter (`s` in `[-1e-12, 1 + 1e-12]`), with room to spare: `1e-9 |e|_∞`.
const SEGMENT_SLACK: f64 = 1e-9;

impl NoFlyZones {
    /// No zones: open airspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// The zones given.
    ///
    /// # Errors
    ///
    /// [`Error::DuplicateZone`] for two zones of the same name (the name is what error
    /// messages and plans identify a zone by).
    pub fn from_zones(zones: Vec<NoFlyZone>) -> Result<Self> {
        for (k, z) in zones.iter().enumerate() {
            if zones[..k].iter().any(|o| o.name == z.name) {
                return Err(Error::DuplicateZone {
                    zone: z.name.clone(),
                });
            }
        }
        Ok(Self { zones })
    }

    /// The zones.
    pub fn zones(&self) -> &[NoFlyZone] {
        &self.zones
    }

    /// Whether there are no zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// The first zone whose closed region contains the point `(p[0], p[1])`.
    pub fn zone_containing<const D: usize>(&self, p: &SVector<f64, D>) -> Option<usize> {
        if D < 2 {
            return None;
        }
        let q = Vector2::new(p[0], p[1]);
        self.zones.iter().position(|z| z.polygon.contains(&q))
    }

    /// The nearest state outside every zone of a drone whose estimated position lies in
    /// one (`None` when it lies in none): the closed loop's recovery from estimation
    /// noise ([`crate::RecedingHorizon`]), so that a mission is not aborted because the
    /// command centre's estimate of a drone flying along a zone's edge fell inside it.
    ///
    /// # Math
    ///
    /// With `q` the position in zone `Z`, `b` the nearest point of `Z`'s boundary (the
    /// nearest of the edges' orthogonal projections) and `n = (b - q) / |b - q|` the way
    /// out (the edge's outward normal when `q` is on it):
    ///
    /// ```text
    /// q' = b + m n,        m = RECOVERY_MARGIN = 1 m
    /// v' = v - min(0, v·n) n           (the inward normal speed removed)
    /// ```
    ///
    /// repeated from `q'` when it lies in another zone (at most 8 times; `None` then
    /// would be wrong, so the last state is returned and the zone check of
    /// [`crate::Problem::with_no_fly`] names the zone). Other state components are kept.
    /// The state moves by `|q - b| + m`: the least distance that leaves the zone, plus
    /// the margin.
    pub fn recovered_state<const S: usize, const D: usize>(
        &self,
        state: &SVector<f64, S>,
    ) -> Option<SVector<f64, S>> {
        if D < 2 || S < 2 * D {
            return None;
        }
        let mut x = *state;
        let mut z = self.zone_containing(&SVector::<f64, D>::from_fn(|c, _| x[c]))?;
        for _ in 0..8 {
            let q = Vector2::new(x[0], x[1]);
            let poly = &self.zones[z].polygon;
            let ccw = poly.is_counter_clockwise();
            let mut best: Option<(f64, Vector2<f64>, Vector2<f64>)> = None;
            for (a, c) in poly.edges() {
                let e = c - a;
                let len2 = e.norm_squared();
                let t = if len2 > 0.0 {
                    ((q - a).dot(&e) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let b = a + e * t;
                let d = (b - q).norm();
                // The edge's outward normal: right of the edge for a counter-clockwise
                // polygon, left for a clockwise one.
                let out = if ccw {
                    Vector2::new(e.y, -e.x)
                } else {
                    Vector2::new(-e.y, e.x)
                };
                if best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, b, out));
                }
            }
            let (d, b, out) = best?;
            let n = if d > 0.0 {
                (b - q) / d
            } else {
                out.normalize()
            };
            let p = b + n * RECOVERY_MARGIN;
            x[0] = p.x;
            x[1] = p.y;
            let v = Vector2::new(x[D], x[D + 1]);
            let vn = v.dot(&n);
            if vn < 0.0 {
                x[D] -= vn * n.x;
                x[D + 1] -= vn * n.y;
            }
            match self.zone_containing(&SVector::<f64, D>::from_fn(|c, _| x[c])) {
                Some(next) => z = next,
                None => break,
            }
        }
        Some(x)
    }

    /// The first interval of the noise-free path of a drone of `model` from the state
    /// `start` under `commands` whose continuous-time path touches a zone (`None`: the
    /// whole path keeps out of every zone, at every instant).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a spatial dimension below 2;
    /// [`Error::Dynamics`] for a command inadmissible for the model or a non-finite state.
    pub fn path_violation<const S: usize, const D: usize>(
        &self,
        model: &DroneModel<S, D>,
        start: &SVector<f64, S>,
        commands: &[Command<D>],
    ) -> Result<Option<Violation>> {
        if self.zones.is_empty() {
            return Ok(None);
        }
        if D < 2 {
            return Err(Error::DimensionMismatch {
                what: "spatial dimension of a drone in no-fly zones (at least 2)",
                expected: 2,
                found: D,
            });
        }
        let (g, dt) = (model.params().viscosity, model.interval());
        let mut x = *start;
        for (k, c) in commands.iter().enumerate() {
            let arc = Arc {
                p0: Vector2::new(x[0], x[1]),
                v0: Vector2::new(x[D], x[D + 1]),
                u: Vector2::new(c.value()[0], c.value()[1]),
                g,
                dt,
            };
            if let Some(zone) = self.zones.iter().position(|z| arc.touches(&z.polygon)) {
                return Ok(Some(Violation { zone, interval: k }));
            }
            x = model.step_mean(&x, c)?;
        }
        Ok(None)
    }

    /// Whether the noise-free path touches a zone at one of its sample instants `1..=n`
    /// only (the start not counted). The weak check the exact one replaces: kept as a
    /// negative control for the tests (a path may cut a corner between two samples).
    ///
    /// # Errors
    ///
    /// As [`NoFlyZones::path_violation`].
    pub fn sample_violation<const S: usize, const D: usize>(
        &self,
        model: &DroneModel<S, D>,
        start: &SVector<f64, S>,
        commands: &[Command<D>],
    ) -> Result<Option<Violation>> {
        let mut x = *start;
        for (k, c) in commands.iter().enumerate() {
            x = model.step_mean(&x, c)?;
            let p = DroneModel::<S, D>::position(&x);
            if let Some(zone) = self.zone_containing(&p) {
                return Ok(Some(Violation { zone, interval: k }));
            }
        }
        Ok(None)
    }
}

/// How the seed's rendezvous command set `S_ij` of a drone keeps out of the no-fly zones.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RendezvousStatus {
    /// The direct command set (rendezvous, then follow) keeps out of every zone (always
    /// so in open airspace).
    Direct,
    /// The direct set would touch a zone; it was replaced by a go-around through
    /// `waypoints` outward-offset zone corners, then the rendezvous and the follow: one
    /// corner, two consecutive corners of one zone, or (a maze) the shortest path through
    /// the visibility graph of every zone's offset corners.
    Repaired {
        /// The number of way points (1 or more).
        waypoints: usize,
    },
    /// No direct or go-around command set found keeps out of the zones: the rendezvous is
    /// unreachable by an admissible path (its point lies in a zone, or no path of the
    /// visibility graph of the offset corners is flown within the horizon, meeting `P_j`
    /// and keeping out). The drone flies another admissible command set
    /// of its own instead (the nearest rendezvous step that is reachable, else coasting
    /// when that keeps out), or, when it has none, the direct set, which the plan then
    /// reports in [`crate::Plan::zone_violations`].
    Unreachable,
    /// The rendezvous is unreachable by the go-arounds searched, but a one-corner
    /// go-around keeps out of every zone and comes nearest: the drone flies it, though it
    /// misses `P_j` by more than the direct set does (the seed's tolerance for "meets":
    /// the direct set's miss plus 1 mm). Seen with the maze search off or failing.
    NearestApproach {
        /// The number of way points of the set flown (1).
        waypoints: usize,
        /// Its miss `|p_j(u) - P_j|` at the rendezvous step, metres (its nearest approach
        /// to `P_j` at step `j`).
        miss: f64,
    },
}

impl RendezvousStatus {
    /// Whether the rendezvous is met by an admissible path (direct or repaired):
    /// `false` for [`Self::Unreachable`] and [`Self::NearestApproach`].
    pub fn is_reachable(&self) -> bool {
        matches!(self, Self::Direct | Self::Repaired { .. })
    }

    /// Whether the drone flies this rendezvous's own admissible command set (reachable,
    /// or its nearest approach): the seed's rule for which sets stand and which fly the
    /// nearest other one, unchanged from before [`Self::NearestApproach`] was told apart.
    pub(crate) fn flies_own_set(&self) -> bool {
        !matches!(self, Self::Unreachable)
    }
}

/// The seed's command sets with the zones respected: `options[(i T + j) T ..][..T]` is
/// drone `i`'s set for the rendezvous at step `j + 1`, `status[i T + j]` how it was made.
pub(crate) struct SeedOptions<const D: usize> {
    pub(crate) commands: Vec<Command<D>>,
    pub(crate) status: Vec<RendezvousStatus>,
}

/// The go-around candidates of one rendezvous: a chain of way points, each reached at
/// its step, then the rendezvous point at step `j`, then the follow controller.
#[allow(clippy::too_many_arguments)]
fn chain<const S: usize, const D: usize>(
    model: &DroneModel<S, D>,
    start: &SVector<f64, S>,
    stops: &[(SVector<f64, D>, usize)],
    points: &[SVector<f64, D>],
    j: usize,
    follow: &swarm_dyn::FollowSettings,
    out: &mut [Command<D>],
) -> Result<(f64, f64)> {
    let mut x = *start;
    let mut from = 0;
    for (w, m) in stops
        .iter()
        .copied()
        .chain(core::iter::once((points[j - 1], j)))
    {
        model.rendezvous_into(&x, &w, &mut out[from..m])?;
        for c in &out[from..m] {
            x = model.step_mean(&x, c)?;
        }
        from = m;
    }
    let miss = (DroneModel::<S, D>::position(&x) - points[j - 1]).norm();
    if j < out.len() {
        model.follow_into(&x, &points[j - 1], &points[j..], follow, &mut out[j..])?;
    }
    let effort = out.iter().map(|c| c.value().norm_squared()).sum();
    Ok((miss, effort))
}

/// Whether the closed segment `[a, b]` keeps out of every zone: neither end in a zone's
/// closed region and no zone edge meeting it (touching counts as entering).
fn segment_clear(zones: &NoFlyZones, a: &Vector2<f64>, b: &Vector2<f64>) -> bool {
    let (lo, hi) = (
        Vector2::new(a.x.min(b.x), a.y.min(b.y)),
        Vector2::new(a.x.max(b.x), a.y.max(b.y)),
    );
    zones.zones().iter().all(|z| {
        let p = z.polygon();
        let (min, max) = p.bounding_box();
        if hi.x < min.x || lo.x > max.x || hi.y < min.y || lo.y > max.y {
            return true;
        }
        !p.contains(a) && !p.contains(b) && !p.edges().any(|(c, d)| segments_intersect(a, b, c, d))
    })
}

/// The shortest path from `from` to `to` in the visibility graph of `nodes` (every pair
/// joined by a straight segment that keeps out of the zones, [`segment_clear`]; `open`
/// caches the node-to-node visibility), as the intermediate nodes in order; `None` when
/// `to` is not connected to `from`.
///
/// # Math
///
/// Dijkstra's algorithm on the dense graph, `O(n²)` (E. W. Dijkstra, "A note on two
/// problems in connexion with graphs", Numerische Mathematik 1, 1959); the visibility
/// graph contains a shortest obstacle-avoiding path between two points through obstacle
/// vertices (Lozano-Pérez & Wesley, CACM 22, 1979), here through their outward offsets.
fn visibility_path(
    zones: &NoFlyZones,
    nodes: &[Vector2<f64>],
    open: &[bool],
    from: &Vector2<f64>,
    to: &Vector2<f64>,
) -> Option<Vec<Vector2<f64>>> {
    let n = nodes.len();
    if segment_clear(zones, from, to) {
        return Some(Vec::new());
    }
    // Node n is `from`, n + 1 is `to`.
    let from_sees: Vec<bool> = nodes
        .iter()
        .map(|w| segment_clear(zones, from, w))
        .collect();
    let to_sees: Vec<bool> = nodes.iter().map(|w| segment_clear(zones, w, to)).collect();
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut done = vec![false; n];
    for k in 0..n {
        if from_sees[k] {
            dist[k] = (nodes[k] - from).norm();
        }
    }
    let (mut best, mut last) = (f64::INFINITY, usize::MAX);
    while let Some(u) = (0..n)
        .filter(|&k| !done[k] && dist[k].is_finite())
        .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
    {
        if dist[u] >= best {
            break;
        }
        done[u] = true;
        if to_sees[u] {
            let d = dist[u] + (to - nodes[u]).norm();
            if d < best {
                (best, last) = (d, u);
            }
        }
        for k in 0..n {
            if !done[k] && open[u * n + k] {
                let d = dist[u] + (nodes[k] - nodes[u]).norm();
                if d < dist[k] {
                    dist[k] = d;
                    prev[k] = u;
                }
            }
        }
    }
    if last == usize::MAX {
        return None;
    }
    let mut path = vec![nodes[last]];
    let mut k = last;
    while prev[k] != usize::MAX {
        k = prev[k];
        path.push(nodes[k]);
    }
    path.reverse();
    Some(path)
}

/// A visibility graph of offset corners: the nodes and the dense node-to-node visibility
/// (`open[a n + b]`).
type VisibilityGraph = (Vec<Vector2<f64>>, Vec<bool>);

/// The points at arc lengths `s` along the polyline `nodes` (cumulative lengths
/// `lengths`, `lengths[0] = 0`), clamped to its ends.
fn along(nodes: &[Vector2<f64>], lengths: &[f64], s: f64) -> Vector2<f64> {
    let k = lengths.partition_point(|&l| l <= s);
    if k == 0 {
        return nodes[0];
    }
    if k >= nodes.len() {
        return nodes[nodes.len() - 1];
    }
    let (l0, l1) = (lengths[k - 1], lengths[k]);
    let w = if l1 > l0 { (s - l0) / (l1 - l0) } else { 0.0 };
    nodes[k - 1] + (nodes[k] - nodes[k - 1]) * w
}

/// The speed fractions of the maze repair's timings: the drone is sent along the path
/// at `κ` times the distance a full command covers from rest, `κ` in this list (slower
/// turns overshoot the corners less), and at uniform speed.
const MAZE_PACES: [f64; 5] = [1.0, 0.8, 0.6, 0.45, 0.3];

/// The corner offsets of the maze repair's visibility graphs, as fractions of each zone's
/// size (its bounding-box diagonal), one graph each: besides the corner go-arounds' 10 %
/// and 30 %, 2 % and 5 %, since in a maze the passages are narrow against a long wall's
/// size.
const MAZE_MARGINS: [f64; 4] = [0.02, 0.05, 0.1, 0.3];

/// The seed's command sets for the problem: the table's own when there are no zones (the
/// same numbers as without this module), else each set checked and, when it would touch a
/// zone, repaired by a go-around (one outward-offset convex corner of any zone, or two
/// consecutive corners of one zone, at every choice of steps before the rendezvous; among
/// the admissible candidates that meet `P_j` as closely as the direct set, to 1 mm, the
/// one of least miss, then least effort `Σ|u|²`), else by the shortest path through the
/// visibility graph of the offset corners (a maze of zones: [`visibility_path`]; the drone
/// sent along that polyline, one point per step at the paces [`MAZE_PACES`]; the same
/// admissibility and score), or replaced ([`RendezvousStatus::Unreachable`]: no graph path whose commands
/// meet `P_j` within the horizon and keep out).
pub(crate) fn seed_options<U: utility::Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &crate::Problem<'_, U, S, D>,
    table: &crate::seed::Rendezvous<D>,
    points: &[SVector<f64, D>],
    follow: &swarm_dyn::FollowSettings,
    maze: bool,
) -> Result<SeedOptions<D>> {
    let (t, nd) = (problem.horizon, problem.starts.len());
    let mut commands = Vec::with_capacity(nd * t * t);
    for i in 0..nd {
        for j in 1..=t {
            commands.extend_from_slice(table.plan(i, j)?);
        }
    }
    let mut status = vec![RendezvousStatus::Direct; nd * t];
    let Some(zones) = problem.no_fly else {
        return Ok(SeedOptions { commands, status });
    };
    // Way points: every zone's convex corners pushed out by 10 % and 30 % of its size.
    let mut singles: Vec<Vector2<f64>> = Vec::new();
    let mut pairs: Vec<(Vector2<f64>, Vector2<f64>)> = Vec::new();
    for z in zones.zones() {
        let (min, max) = z.polygon().bounding_box();
        let size = (max - min).norm();
        for f in [0.1, 0.3] {
            let corners = z.polygon().outward_corners(f * size);
            for (k, w) in corners.iter().enumerate() {
                singles.push(*w);
                let next = corners[(k + 1) % corners.len()];
                if corners.len() > 1 {
                    pairs.push((*w, next));
                    pairs.push((next, *w));
                }
            }
        }
    }
    // The visibility graphs (one per offset, corners outside every zone), built on first
    // need: the maze repair runs only where the one- and two-corner repairs fail.
    let mut graphs: Option<Vec<VisibilityGraph>> = None;
    let build_graphs = || -> Vec<VisibilityGraph> {
        MAZE_MARGINS
            .iter()
            .map(|&f| {
                let nodes: Vec<Vector2<f64>> = zones
                    .zones()
                    .iter()
                    .flat_map(|z| {
                        let (min, max) = z.polygon().bounding_box();
                        z.polygon().outward_corners(f * (max - min).norm())
                    })
                    .filter(|w| zones.zone_containing(w).is_none())
                    .collect();
                let n = nodes.len();
                let mut open = vec![false; n * n];
                for a in 0..n {
                    for b in a + 1..n {
                        let clear = segment_clear(zones, &nodes[a], &nodes[b]);
                        open[a * n + b] = clear;
                        open[b * n + a] = clear;
                    }
                }
                (nodes, open)
            })
            .collect()
    };
    let mut buf = vec![Command::<D>::zero(); t];
    for i in 0..nd {
        let model = problem.model(i);
        let start = problem.starts[i].mean;
        for j in 1..=t {
            let base = (i * t + (j - 1)) * t;
            if problem
                .zone_violation(i, &start, &commands[base..base + t])?
                .is_none()
            {
                continue;
            }
            // A go-around must meet P_j as closely as the direct set does (to 1 mm): an
            // admissible path that misses the rendezvous is no repair of it.
            let direct_miss = table
                .report(i, j)
                .ok_or(Error::Internal(
                    "the rendezvous table has no report for S_ij",
                ))?
                .miss;
            let tolerance = direct_miss + 1e-3;
            // A rendezvous point inside a zone is met by no admissible path.
            if zones.zone_containing(&points[j - 1]).is_some() {
                status[i * t + (j - 1)] = RendezvousStatus::Unreachable;
                continue;
            }
            let mut best: Option<((f64, f64), usize)> = None;
            let keep = |best: &mut Option<((f64, f64), usize)>,
                        buf: &[Command<D>],
                        score: (f64, f64),
                        n: usize,
                        found: &mut [Command<D>]| {
                if best.is_none_or(|(b, _)| score < b) {
                    *best = Some((score, n));
                    found.copy_from_slice(buf);
                }
            };
            let mut found = vec![Command::<D>::zero(); t];
            // Keep 3-D way points at the drone's own height.
            let at_height = |w: &Vector2<f64>| {
                SVector::<f64, D>::from_fn(|c, _| if c < 2 { w[c] } else { start[c] })
            };
            for w in &singles {
                for m in 1..j {
                    let score = chain(
                        model,
                        &start,
                        &[(at_height(w), m)],
                        points,
                        j,
                        follow,
                        &mut buf,
                    )?;
                    if problem.zone_violation(i, &start, &buf)?.is_none() {
                        keep(&mut best, &buf, score, 1, &mut found);
                    }
                }
            }
            if best.is_none() {
                for (a, b) in &pairs {
                    for m1 in 1..j {
                        for m2 in m1 + 1..j {
                            let stops = [(at_height(a), m1), (at_height(b), m2)];
                            let score = chain(model, &start, &stops, points, j, follow, &mut buf)?;
                            if score.0 <= tolerance
                                && problem.zone_violation(i, &start, &buf)?.is_none()
                            {
                                keep(&mut best, &buf, score, 2, &mut found);
                            }
                        }
                    }
                }
            }
            // A one-corner candidate is kept whatever its miss (as before the maze
            // search); one that misses `P_j` by more than the direct set is no repair of
            // it, so the maze search runs then too, and its candidates (which meet `P_j`)
            // win on the miss.
            let unrepaired = best.is_none_or(|((miss, _), _)| miss > tolerance);
            if maze && unrepaired && D >= 2 && j > 1 {
                // A maze: the shortest path through the visibility graph of the corners.
                let graphs = graphs.get_or_insert_with(build_graphs);
                let from = Vector2::new(start[0], start[1]);
                let to = Vector2::new(points[j - 1][0], points[j - 1][1]);
                for (nodes, open) in graphs.iter() {
                    let Some(path) = visibility_path(zones, nodes, open, &from, &to) else {
                        continue;
                    };
                    if path.is_empty() {
                        continue;
                    }
                    let mut nodes = Vec::with_capacity(path.len() + 2);
                    nodes.push(from);
                    nodes.extend_from_slice(&path);
                    nodes.push(to);
                    let mut lengths = vec![0.0];
                    for w in nodes.windows(2) {
                        lengths.push(lengths[lengths.len() - 1] + (w[1] - w[0]).norm());
                    }
                    let total = lengths[lengths.len() - 1];
                    // Full-command distance from rest: Vmax (τ - (1 - e^{-g τ}) / g).
                    let prm = model.params();
                    let (g, vmax, dt) = (prm.viscosity, prm.vmax, prm.interval);
                    let reach = |tau: f64| {
                        if g > 1e-12 {
                            vmax * (tau - (1.0 - (-g * tau).exp()) / g)
                        } else {
                            vmax * tau
                        }
                    };
                    let paces = MAZE_PACES.iter().map(Some).chain(core::iter::once(None));
                    for pace in paces {
                        let stops: Vec<(SVector<f64, D>, usize)> = (1..j)
                            .map(|m| {
                                let s = match pace {
                                    Some(k) => (k * reach(m as f64 * dt)).min(total),
                                    None => total * m as f64 / j as f64,
                                };
                                (at_height(&along(&nodes, &lengths, s)), m)
                            })
                            .collect();
                        let score = chain(model, &start, &stops, points, j, follow, &mut buf)?;
                        if score.0 <= tolerance
                            && problem.zone_violation(i, &start, &buf)?.is_none()
                        {
                            keep(&mut best, &buf, score, path.len(), &mut found);
                        }
                    }
                }
            }
            match best {
                // Only the one-corner candidates are kept whatever their miss: a set that
                // misses `P_j` by more than the tolerance is flown but labelled as not
                // meeting it.
                Some(((miss, _), waypoints)) if miss > tolerance => {
                    commands[base..base + t].copy_from_slice(&found);
                    status[i * t + (j - 1)] = RendezvousStatus::NearestApproach { waypoints, miss };
                }
                Some((_, waypoints)) => {
                    commands[base..base + t].copy_from_slice(&found);
                    status[i * t + (j - 1)] = RendezvousStatus::Repaired { waypoints };
                }
                None => status[i * t + (j - 1)] = RendezvousStatus::Unreachable,
            }
        }
        // The unreachable rendezvous fly the nearest reachable one's set, else coast when
        // coasting keeps out, else stay as they are (reported by the plan).
        let coast = vec![Command::<D>::zero(); t];
        let coast_ok = problem.zone_violation(i, &start, &coast)?.is_none();
        for j in 0..t {
            if status[i * t + j].flies_own_set() {
                continue;
            }
            let nearest = (0..t)
                .filter(|&k| status[i * t + k].flies_own_set())
                .min_by_key(|&k| (k.abs_diff(j), k));
            let base = (i * t + j) * t;
            match nearest {
                Some(k) => {
                    let src = (i * t + k) * t;
                    commands.copy_within(src..src + t, base);
                }
                None if coast_ok => commands[base..base + t].copy_from_slice(&coast),
                None => {}
            }
        }
    }
    Ok(SeedOptions { commands, status })
}

/// The number of drones whose path under `commands` (drone-major, `Nd T`) touches a zone.
pub(crate) fn violations<U: utility::Utility<D> + ?Sized, const S: usize, const D: usize>(
    problem: &crate::Problem<'_, U, S, D>,
    commands: &[Command<D>],
) -> Result<usize> {
    if problem.no_fly.is_none() {
        return Ok(0);
    }
    let t = problem.horizon;
    let mut count = 0;
    for (i, g) in problem.starts.iter().enumerate() {
        if problem
            .zone_violation(i, &g.mean, &commands[i * t..(i + 1) * t])?
            .is_some()
        {
            count += 1;
        }
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use nalgebra::Vector2;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{Arc, Polygon};

    /// The obvious wrong filter: the box of the chord alone, without the curvature term,
    /// in front of the exact check. An arc bowing into a zone between two end points
    /// outside its box is missed.
    fn touches_chord_only(arc: &Arc, polygon: &Polygon) -> bool {
        let p1 = arc.position(arc.dt);
        let (lo, hi) = (arc.p0.inf(&p1), arc.p0.sup(&p1));
        let (min, max) = polygon.bounding_box();
        if hi.x < min.x || lo.x > max.x || hi.y < min.y || lo.y > max.y {
            return false;
        }
        arc.touches_exact(polygon)
    }

    /// The second wrong variant: the exact check with the bisection shortcut's bracket
    /// lacking its curvature term (the end values alone).
    fn touches_flat_bracket(arc: &Arc, polygon: &Polygon) -> bool {
        polygon.contains(&arc.p0)
            || polygon
                .edges()
                .any(|(a, b)| arc.touches_segment(a, b, Some(0.0)))
    }

    fn polygons() -> Vec<Polygon> {
        [
            // The bench's wall and L, a triangle and a thin sliver.
            vec![[-40.0, -50.0], [40.0, -50.0], [40.0, -40.0], [-40.0, -40.0]],
            vec![
                [-30.0, -110.0],
                [-30.0, -90.0],
                [30.0, -90.0],
                [30.0, -100.0],
                [-20.0, -100.0],
                [-20.0, -110.0],
            ],
            vec![[10.0, 10.0], [60.0, 20.0], [25.0, 55.0]],
            vec![[-80.0, 30.0], [-20.0, 30.0], [-20.0, 30.5], [-80.0, 30.5]],
        ]
        .iter()
        .map(|v| Polygon::new(v).unwrap())
        .collect()
    }

    #[test]
    fn filtered_touches_agrees_with_the_exact_check() {
        // 40 000 random arcs (g = 1 and 0.2, dt = 1 and 2.5, |v0|, |u| up to 40), half
        // of them aimed to end near a vertex or an edge point of a polygon (grazing
        // cases), against 4 polygons: the filtered and the exact check must agree on
        // every one. Of these, thousands touch and thousands are decided by a filter.
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let zones = polygons();
        let (mut agree_touch, mut chord_wrong, mut flat_wrong) = (0, 0, 0);
        for n in 0..40_000 {
            let g = if n % 2 == 0 { 1.0 } else { 0.2 };
            let dt = if n % 3 == 0 { 2.5 } else { 1.0 };
            let mut v =
                || Vector2::new(rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0));
            let (v0, u) = (v(), v());
            let mut arc = Arc {
                p0: Vector2::zeros(),
                v0,
                u,
                g,
                dt,
            };
            let polygon = &zones[n % zones.len()];
            if n % 2 == 0 {
                arc.p0 = Vector2::new(
                    rng.random_range(-150.0..150.0),
                    rng.random_range(-150.0..150.0),
                );
            } else {
                // End near a point of the boundary: a vertex, or a point along an edge,
                // plus up to 1 m.
                let vs = polygon.vertices();
                let k = rng.random_range(0..vs.len());
                let s = if rng.random_bool(0.5) {
                    0.0
                } else {
                    rng.random_range(0.0..1.0)
                };
                let target = vs[k] + (vs[(k + 1) % vs.len()] - vs[k]) * s;
                let jitter = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                let end = arc.position(dt);
                arc.p0 = target + jitter - end;
            }
            let exact = arc.touches_exact(polygon);
            assert_eq!(arc.touches(polygon), exact, "{arc:?} against {polygon:?}");
            if exact {
                agree_touch += 1;
            }
            if touches_chord_only(&arc, polygon) != exact {
                chord_wrong += 1;
            }
            if touches_flat_bracket(&arc, polygon) != exact {
                flat_wrong += 1;
            }
        }
        assert!(agree_touch > 2000, "only {agree_touch} touching arcs");
        // Negative control: without the curvature term the box filter misses touches.
        assert!(chord_wrong > 0, "the chord-only filter was never wrong");
        // And without it the bisection's bracket decides some crossings wrongly (466 and
        // 33 of the 40 000 with this seed).
        assert!(flat_wrong > 0, "the flat bracket was never wrong");
    }
}
