//! The six platform degrees of freedom and per-DOF vectors.
//!
//! Order and units: x, y, z in the platform fixed frame I (x forward, y right,
//! z down; m, m/s, m/s²) and roll, pitch, yaw as Z-Y-X Euler angles (rad, rad/s, rad/s²).

/// One value per degree of freedom, indexed by [`Dof`] (`x, y, z, roll, pitch, yaw`).
pub type Dof6 = [f64; 6];

/// The DOF names in index order, as [`Dof::name`] gives them.
pub const DOF_NAMES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// A platform degree of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Dof {
    /// Surge, along I's x axis (forward).
    X = 0,
    /// Sway, along I's y axis (right).
    Y = 1,
    /// Heave, along I's z axis (down).
    Z = 2,
    /// Roll φ, about x.
    Roll = 3,
    /// Pitch θ, about y.
    Pitch = 4,
    /// Yaw ψ, about z.
    Yaw = 5,
}

impl Dof {
    /// All six, in index order.
    pub const ALL: [Dof; 6] = [Dof::X, Dof::Y, Dof::Z, Dof::Roll, Dof::Pitch, Dof::Yaw];

    /// Lower-case name as used in CSV columns and reports.
    pub const fn name(self) -> &'static str {
        match self {
            Dof::X => "x",
            Dof::Y => "y",
            Dof::Z => "z",
            Dof::Roll => "roll",
            Dof::Pitch => "pitch",
            Dof::Yaw => "yaw",
        }
    }

    /// Index into a [`Dof6`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// True for roll, pitch and yaw.
    pub const fn is_rotation(self) -> bool {
        (self as usize) >= 3
    }
}
