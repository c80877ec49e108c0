//! Service names, all under one configurable prefix so several stacks (or test runs) can share
//! a machine without seeing each other.

/// Default prefix.
pub const DEFAULT_PREFIX: &str = "bdg";

/// Environment variable that overrides the prefix for every process of a stack.
pub const PREFIX_ENV: &str = "BDG_SERVICE_PREFIX";

/// The names of every service of one stack.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// Names under `prefix` (letters, digits, `_`, `-`, `/`; not empty).
    pub fn new(prefix: &str) -> Result<Self, crate::ValidationError> {
        let ok = !prefix.is_empty()
            && prefix.len() <= 64
            && prefix
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '/');
        if ok {
            Ok(ServiceNames {
                prefix: prefix.trim_end_matches('/').to_string(),
            })
        } else {
            Err(crate::ValidationError::BadServicePrefix)
        }
    }

    /// Names under `$BDG_SERVICE_PREFIX`, or [`DEFAULT_PREFIX`] when it is unset.
    pub fn from_env() -> Result<Self, crate::ValidationError> {
        match std::env::var(PREFIX_ENV) {
            Ok(prefix) => Self::new(&prefix),
            Err(_) => Self::new(DEFAULT_PREFIX),
        }
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn name(&self, leaf: &str) -> String {
        format!("{}/{}", self.prefix, leaf)
    }

    /// [`crate::JointCommand`], executor → robot.
    pub fn joint_command(&self) -> String {
        self.name("robot/joint_command")
    }
    /// [`crate::JointState`], robot → executor.
    pub fn joint_state(&self) -> String {
        self.name("robot/joint_state")
    }
    /// [`crate::HandSense`], robot → executor.
    pub fn hand_sense(&self) -> String {
        self.name("robot/hand_sense")
    }
    /// [`crate::HandState`], hand bridge → recorder, operator, arm bridge.
    pub fn hand_state(&self) -> String {
        self.name("robot/hand_state")
    }
    /// Event: the robot side published a new state (lock-step wake-up of the executor).
    pub fn robot_state_event(&self) -> String {
        self.name("robot/state_ready")
    }
    /// Event: the executor published the command for the latest state (lock-step hand-shake).
    pub fn command_event(&self) -> String {
        self.name("robot/command_ready")
    }
    /// [`crate::ExecutorStatus`], executor → everyone.
    pub fn executor_status(&self) -> String {
        self.name("executor/status")
    }
    /// [`crate::OperatorCommand`], operator → executor.
    pub fn operator_command(&self) -> String {
        self.name("executor/operator_command")
    }
    /// [`crate::GraspSet`], inference (or launcher) → executor.
    pub fn grasp_set(&self) -> String {
        self.name("grasp/grasp_set")
    }
    /// [`crate::ObjectCloud`], perception → inference.
    pub fn object_cloud(&self) -> String {
        self.name("perception/object_cloud")
    }
    /// [`crate::RgbdFrame`], camera → perception.
    pub fn rgbd_frame(&self) -> String {
        self.name("camera/rgbd_frame")
    }
    /// [`crate::ObjectTruth`], simulator → evaluation.
    pub fn object_truth(&self) -> String {
        self.name("sim/object_truth")
    }
    /// [`crate::SimFault`], tests (or an operator's drill) → simulator.
    pub fn sim_fault(&self) -> String {
        self.name("sim/fault")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_live_under_the_prefix() {
        let names = ServiceNames::new("test-42/").expect("valid prefix");
        assert_eq!(names.joint_command(), "test-42/robot/joint_command");
        assert!(ServiceNames::new("").is_err());
        assert!(ServiceNames::new("has space").is_err());
    }
}
