//! Why a model's parameters were rejected: the model, and the rule they break. Every
//! `validate()` of the plant, actuator and sensor models returns this.

/// A model parameter set that breaks a rule, e.g. `arm2: friction must be >= 0`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{model}: {rule}")]
pub struct ParamError {
    /// The model: "arm2", "arm3", "balancer", "motor", "encoder", "tilt sensor", ….
    pub model: &'static str,
    /// The rule broken, with the offending values where it helps.
    pub rule: String,
}

impl ParamError {
    /// `model`'s parameters break `rule`.
    pub fn new(model: &'static str, rule: impl Into<String>) -> ParamError {
        ParamError {
            model,
            rule: rule.into(),
        }
    }
}
