//! Errors of the simulator library.

/// Why a simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The URDF text does not parse.
    #[error("URDF: {0}")]
    Urdf(String),
    /// A link the simulator needs is missing from the URDF (or has no body after loading).
    #[error("URDF: link `{0}` missing or without a body")]
    MissingLink(String),
    /// A joint the simulator needs is missing from the URDF or has the wrong type.
    #[error("URDF: joint `{name}`: {reason}")]
    BadJoint { name: String, reason: &'static str },
    /// The robot model is not usable for the onboard control (geometry, masses).
    #[error("robot model: {0}")]
    Model(String),
    /// The URDF does not give the robot model every process shares.
    #[error("robot model")]
    Description(#[from] tita_model::ModelError),
    /// The configuration does not fit the robot model.
    #[error("config: {key}: {reason}")]
    Config { key: &'static str, reason: String },
    /// The balance LQR could not be solved for the model and its weights.
    #[error("the balance LQR has no solution for the model with sim.balance_q and sim.balance_r")]
    Lqr(#[from] crate::lqr::LqrError),
}
