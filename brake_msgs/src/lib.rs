//! Rust mirror of the `brake_msgs` ROS 2 interface package in this directory.
//!
//! Each struct mirrors its `msg/*.msg` file field for field and in order (CDR serialises
//! fields in declaration order, so the order is part of the wire format). The `.msg` texts
//! are embedded for MCAP schemas. SI units, as documented in the .msg files.

pub mod standard;

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `brake_msgs/msg/ForceDemand` (msg/ForceDemand.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ForceDemand {
    pub header: Header,
    /// F_S,set [N].
    pub force: f64,
}

/// `brake_msgs/msg/BrakeState` (msg/BrakeState.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BrakeState {
    pub header: Header,
    /// p [Pa]
    pub pressure: f64,
    /// F_N [N]
    pub normal_force: f64,
    /// F_R [N]
    pub friction_force: f64,
    /// F_S [N]
    pub supporting_force: f64,
    /// M_Br [N m]
    pub brake_torque: f64,
    /// mu [1]
    pub friction_coefficient: f64,
    /// alpha [1]
    pub alpha: f64,
    /// y [m]
    pub spool_position: f64,
    /// x [m]
    pub piston_position: f64,
    /// dx/dt [m/s]
    pub piston_velocity: f64,
    /// omega [rad/s]
    pub angular_velocity: f64,
    /// [K]
    pub disc_temperature: f64,
    /// dy [m]
    pub suspension_travel: f64,
    /// dx [m]
    pub arm_length_change: f64,
}

/// `brake_msgs/msg/ValveCommand` (msg/ValveCommand.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ValveCommand {
    pub header: Header,
    /// y [m]
    pub spool_position: f64,
    /// F_S,set [N]
    pub set_force: f64,
    /// One of the `MODE_*` constants.
    pub mode: u8,
}

impl ValveCommand {
    pub const MODE_HYDROMECHANICAL: u8 = 0;
    pub const MODE_OPEN_LOOP: u8 = 1;
    pub const MODE_SAFE_FALLBACK: u8 = 2;
}

/// `brake_msgs/msg/SupportingForce` (msg/SupportingForce.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SupportingForce {
    pub header: Header,
    /// F_S [N], signed.
    pub force: f64,
}

/// `brake_msgs/msg/Friction` (msg/Friction.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Friction {
    pub header: Header,
    /// mu [1]
    pub friction_coefficient: f64,
}

/// `brake_msgs/msg/Suspension` (msg/Suspension.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Suspension {
    pub header: Header,
    /// dy [m]
    pub suspension_travel: f64,
    /// dx [m]
    pub arm_length_change: f64,
}

/// The `.msg` definitions, by ROS type name.
pub const MSG_DEFINITIONS: &[(&str, &str)] = &[
    (
        "brake_msgs/msg/ForceDemand",
        include_str!("../msg/ForceDemand.msg"),
    ),
    (
        "brake_msgs/msg/BrakeState",
        include_str!("../msg/BrakeState.msg"),
    ),
    (
        "brake_msgs/msg/ValveCommand",
        include_str!("../msg/ValveCommand.msg"),
    ),
    (
        "brake_msgs/msg/SupportingForce",
        include_str!("../msg/SupportingForce.msg"),
    ),
    (
        "brake_msgs/msg/Friction",
        include_str!("../msg/Friction.msg"),
    ),
    (
        "brake_msgs/msg/Suspension",
        include_str!("../msg/Suspension.msg"),
    ),
];

/// Field names of a .msg text in order, skipping comments and constants.
pub fn msg_field_names(msg: &str) -> Vec<String> {
    msg.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .filter_map(|l| l.split_whitespace().nth(1).map(str::to_string))
        .collect()
}
