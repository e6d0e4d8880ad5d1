//! Hand-written baselines that the criterion benches compare the workspace against.
