//! Reference outputs of a careful float64 filter and smoother, which filterpy 2.0.0,
//! pykalman 0.11.2, simdkalman 1.0.4, Stone Soup 1.9.1 and statsmodels 0.15.0 agree with
//! to about 1e-12 (see `tests/data/README.md` for their provenance, fields and time
//! convention).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::{DISCRETISATION_REL, REFERENCE_REL};
use common::{assert_close_mat, assert_close_scaled, assert_close_slice};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector4};
use serde_json::Value;
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian};

fn load(name: &str) -> Value {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("reference file present");
    serde_json::from_str(&text).expect("valid JSON")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn vec4(v: &Value) -> Vector4<f64> {
    Vector4::from_fn(|i, _| f(&v[i]))
}

fn mat4(v: &Value) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| f(&v[i][j]))
}

struct Case {
    data: Value,
    model: LinearGaussian<f64, 4, 2>,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
}

fn case(name: &str) -> Case {
    let data = load(name);
    let g = f(&data["g"]);
    let q = f(&data["q"]);
    let r = f(&data["r"]);
    let dt = f(&data["Delta"]);
    let target = ContinuousModel::viscous(g, q).unwrap();
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let model =
        LinearGaussian::from_continuous(&target, dt, c, Matrix2::identity() * (r * r)).unwrap();
    let prior = Gaussian::new(vec4(&data["m0"]), mat4(&data["P0"])).unwrap();
    let fixes = data["measurements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            if m.is_null() {
                Fix::missing()
            } else {
                Fix::partial([m[0].as_f64(), m[1].as_f64()])
            }
        })
        .collect();
    Case {
        data,
        model,
        prior,
        fixes,
    }
}

fn check_case(name: &str) {
    let Case {
        data,
        model,
        prior,
        fixes,
    } = case(name);
    let reference = &data["reference"];
    // The discretisation equals the reference's T and Q.
    assert_close_mat(
        model.transition(),
        &mat4(&data["T"]),
        DISCRETISATION_REL,
        "T",
    );
    assert_close_mat(
        model.process_cov(),
        &mat4(&data["Q"]),
        DISCRETISATION_REL,
        "Q",
    );
    assert!(model.observation_is_selection() && model.transition_is_kinematic());

    for general in [false, true] {
        let m = if general {
            model.clone().without_structure()
        } else {
            model.clone()
        };
        let kf = KalmanFilter::new(&m);
        let out = kf.filter(&prior, &fixes).unwrap();
        let n = fixes.len();
        for k in 0..n {
            let tag = format!("{name} general={general} step {}", k + 1);
            assert_close_slice(
                out.predicted[k].mean.as_slice(),
                vec4(&reference["predicted_means"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} predicted mean"),
            );
            assert_close_scaled(
                out.predicted[k].cov.as_slice(),
                mat4(&reference["predicted_covs"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} predicted cov"),
            );
            assert_close_slice(
                out.filtered[k].mean.as_slice(),
                vec4(&reference["filtered_means"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} filtered mean"),
            );
            assert_close_scaled(
                out.filtered[k].cov.as_slice(),
                mat4(&reference["filtered_covs"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} filtered cov"),
            );
            assert_close_slice(
                &[out.log_likelihood_terms[k]],
                &[f(&reference["loglik_terms"][k])],
                REFERENCE_REL,
                &format!("{tag} loglik term"),
            );
        }
        assert_close_slice(
            &[out.log_likelihood],
            &[f(&reference["loglik"])],
            REFERENCE_REL,
            &format!("{name} loglik"),
        );

        let smoothed = kf.smooth(&out).unwrap();
        assert_eq!(smoothed.states.len(), n + 1);
        for k in 0..n {
            let tag = format!("{name} general={general} smoothed step {}", k + 1);
            assert_close_slice(
                smoothed.states[k + 1].mean.as_slice(),
                vec4(&reference["smoothed_means"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} mean"),
            );
            assert_close_scaled(
                smoothed.states[k + 1].cov.as_slice(),
                mat4(&reference["smoothed_covs"][k]).as_slice(),
                REFERENCE_REL,
                &format!("{tag} cov"),
            );
        }
        assert_close_slice(
            smoothed.states[0].mean.as_slice(),
            vec4(&reference["smoothed_x0_mean"]).as_slice(),
            REFERENCE_REL,
            &format!("{name} smoothed x0 mean"),
        );
        assert_close_scaled(
            smoothed.states[0].cov.as_slice(),
            mat4(&reference["smoothed_x0_cov"]).as_slice(),
            REFERENCE_REL,
            &format!("{name} smoothed x0 cov"),
        );

        let fc = &reference["forecast"];
        let horizon = fc["h"].as_array().unwrap().len();
        let forecast = kf.forecast_after(&out, horizon).unwrap();
        assert_eq!(forecast.present(), n);
        for h in 1..=horizon {
            let g = forecast.marginal(h).unwrap();
            assert_close_slice(
                g.mean.as_slice(),
                vec4(&fc["means"][h - 1]).as_slice(),
                REFERENCE_REL,
                &format!("{name} forecast mean h={h}"),
            );
            assert_close_scaled(
                g.cov.as_slice(),
                mat4(&fc["covs"][h - 1]).as_slice(),
                REFERENCE_REL,
                &format!("{name} forecast cov h={h}"),
            );
            // The predicted fix: C m and C P Cᵀ + R.
            let y_mean = model.observation() * g.mean;
            let y_cov =
                model.observation() * g.cov * model.observation().transpose() + model.obs_cov();
            let ym = &fc["y_means"][h - 1];
            assert_close_slice(
                y_mean.as_slice(),
                &[f(&ym[0]), f(&ym[1])],
                REFERENCE_REL,
                &format!("{name} forecast y mean h={h}"),
            );
            let yc = &fc["y_covs"][h - 1];
            assert_close_scaled(
                y_cov.as_slice(),
                &[f(&yc[0][0]), f(&yc[1][0]), f(&yc[0][1]), f(&yc[1][1])],
                REFERENCE_REL,
                &format!("{name} forecast y cov h={h}"),
            );
        }
    }
}

#[test]
fn constant_velocity_case_matches_reference_filter_smoother_and_forecast() {
    check_case("cv.json");
}

#[test]
fn viscous_drag_case_matches_reference_filter_smoother_and_forecast() {
    check_case("drag.json");
}

#[test]
fn reference_discretisation_is_recovered_by_van_loan_too() {
    for name in ["cv.json", "drag.json"] {
        let data = load(name);
        let target = ContinuousModel::new(mat4(&data["A"]), mat4(&data["SigmaB"])).unwrap();
        let d = target.discretise(f(&data["Delta"])).unwrap();
        assert_close_mat(&d.transition, &mat4(&data["T"]), DISCRETISATION_REL, "T");
        assert_close_mat(&d.process_cov, &mat4(&data["Q"]), DISCRETISATION_REL, "Q");
    }
}
