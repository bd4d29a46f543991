//! Named presets, shipped as the TOML files under `presets/` (each says where its numbers come
//! from). `motion-server presets show NAME` prints the file itself, so a preset is also the
//! template for a user's own configuration.

/// What a preset configures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum PresetKind {
    /// A washout (`--cueing`).
    Cueing,
    /// A platform (`--platform`).
    Platform,
}

impl PresetKind {
    /// `cueing` or `platform`.
    pub fn name(self) -> &'static str {
        match self {
            PresetKind::Cueing => "cueing",
            PresetKind::Platform => "platform",
        }
    }
}

/// One preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preset {
    /// What it configures.
    pub kind: PresetKind,
    /// Its name, e.g. `moog-mb-e`.
    pub name: &'static str,
    /// The TOML document.
    pub toml: &'static str,
}

impl Preset {
    /// The preset's one-line `description`.
    pub fn description(&self) -> &'static str {
        self.toml
            .lines()
            .find_map(|line| line.strip_prefix("description = \""))
            .and_then(|rest| rest.strip_suffix('"'))
            .unwrap_or("")
    }
}

const PRESETS: &[Preset] = &[
    Preset {
        kind: PresetKind::Cueing,
        name: "moog-mb-e",
        toml: include_str!("../presets/cueing/moog-mb-e.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "classical-third-order",
        toml: include_str!("../presets/cueing/classical-third-order.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "coordinated-ames",
        toml: include_str!("../presets/cueing/coordinated-ames.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "spherical-desdemona",
        toml: include_str!("../presets/cueing/spherical-desdemona.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "spherical-desdemona-g-load",
        toml: include_str!("../presets/cueing/spherical-desdemona-g-load.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "mpc-perceived",
        toml: include_str!("../presets/cueing/mpc-perceived.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "classical-langley",
        toml: include_str!("../presets/cueing/classical-langley.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "classical-langley-ground",
        toml: include_str!("../presets/cueing/classical-langley-ground.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "adaptive-langley",
        toml: include_str!("../presets/cueing/adaptive-langley.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "adaptive-langley-ground",
        toml: include_str!("../presets/cueing/adaptive-langley-ground.toml"),
    },
    Preset {
        kind: PresetKind::Cueing,
        name: "fixed-base",
        toml: include_str!("../presets/cueing/fixed-base.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "stewart-utias",
        toml: include_str!("../presets/platform/stewart-utias.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "moog-mb-e-6dof-24",
        toml: include_str!("../presets/platform/moog-mb-e-6dof-24.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "ames-aamg",
        toml: include_str!("../presets/platform/ames-aamg.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "sph-utias",
        toml: include_str!("../presets/platform/sph-utias.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "hpr-utias",
        toml: include_str!("../presets/platform/hpr-utias.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "langley-vms",
        toml: include_str!("../presets/platform/langley-vms.toml"),
    },
    Preset {
        kind: PresetKind::Platform,
        name: "desdemona",
        toml: include_str!("../presets/platform/desdemona.toml"),
    },
];

/// Every preset, cueing first.
pub fn all() -> &'static [Preset] {
    PRESETS
}

/// The preset of `kind` named `name`.
pub fn find(kind: PresetKind, name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.kind == kind && p.name == name)
}

/// The default washout: `moog-mb-e`.
pub const DEFAULT_CUEING: &str = "moog-mb-e";
/// The default platform: `stewart-utias`.
pub const DEFAULT_PLATFORM: &str = "stewart-utias";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CueingConfig, PlatformConfig};

    #[test]
    fn every_preset_is_valid_and_described() {
        for p in all() {
            let ok = match p.kind {
                PresetKind::Cueing => {
                    CueingConfig::from_toml(p.toml).map(|c| c.description().is_some())
                }
                PresetKind::Platform => {
                    PlatformConfig::from_toml(p.toml).map(|c| c.description().is_some())
                }
            };
            assert_eq!(ok, Ok(true), "{}", p.name);
            assert!(!p.description().is_empty(), "{}", p.name);
        }
    }

    /// Fig. 1 of the ground-handling paper, each DOF at the smaller of its two ends: 1.219 m,
    /// 1.219 m, 0.762 m, 22°, 20°, 32°; 0.610 m/s and 15 °/s; 0.6 g and 50 °/s².
    #[test]
    fn langley_vms_has_the_limits_of_fig_1() {
        let p = PlatformConfig::from_toml(
            find(PresetKind::Platform, "langley-vms")
                .expect("preset")
                .toml,
        )
        .expect("valid");
        let l = p.limits();
        assert_eq!(l.position, [1.219, 1.219, 0.762, 22.0, 20.0, 32.0]);
        assert_eq!(l.velocity, [0.610, 0.610, 0.610, 15.0, 15.0, 15.0]);
        let g = crate::frames::STANDARD_GRAVITY;
        assert!(
            l.acceleration[..3]
                .iter()
                .all(|a| (a - 0.6 * g).abs() < 1e-3)
        );
        assert_eq!(&l.acceleration[3..], &[50.0, 50.0, 50.0]);
    }

    #[test]
    fn stewart_utias_has_pouliot_table_3_limits() {
        let p = PlatformConfig::from_toml(
            find(PresetKind::Platform, "stewart-utias")
                .expect("preset")
                .toml,
        )
        .expect("valid");
        let l = p.limits();
        assert_eq!(l.position, [0.65, 0.59, 0.52, 20.8, 21.3, 20.0]);
        assert_eq!(l.velocity, [0.8, 0.8, 0.8, 34.4, 34.4, 34.4]);
        assert_eq!(l.acceleration, [10.0, 10.0, 10.0, 400.0, 400.0, 400.0]);
    }

    /// Table A.1 in feet and radians, converted: 9 ft, 14.1/17.3 ft/s, 7/10 ft/s², 4/2.8/4.9
    /// rad/s, 6 rad/s² (to the 0.1 deg or 1 mm the preset rounds to).
    #[test]
    fn ames_aamg_has_the_limits_of_table_a_1() {
        let p = PlatformConfig::from_toml(
            find(PresetKind::Platform, "ames-aamg")
                .expect("preset")
                .toml,
        )
        .expect("valid");
        let (position, velocity, acceleration) = p.limits().si();
        let ft = 0.3048;
        let close = |a: f64, b: f64, tolerance: f64| (a - b).abs() <= tolerance;
        assert!((0..3).all(|i| close(position[i], 9.0 * ft, 1e-3)));
        assert!(close(velocity[0], 14.1 * ft, 1e-3) && close(velocity[2], 17.3 * ft, 1e-3));
        assert!(close(acceleration[1], 7.0 * ft, 1e-3) && close(acceleration[2], 10.0 * ft, 1e-3));
        let deg = 0.1f64.to_radians();
        assert!(
            close(velocity[3], 4.0, deg)
                && close(velocity[4], 2.8, deg)
                && close(velocity[5], 4.9, deg)
        );
        assert!((3..6).all(|i| close(acceleration[i], 6.0, deg)));
        let platform = crate::platform::Platform::new(&p);
        assert_eq!(platform.kinematics.joint_names()[3], "pitch_gimbal_rad");
        assert!(!platform.kinematics.has_legs());
    }

    /// The pose limits of a hexapod or gimbal preset are inside its joints' travel. A
    /// centrifuge's are wider on purpose (the arm reaches a circle, the limits are a box around
    /// it): there the box must cover the whole circle the radial drive reaches.
    #[test]
    fn every_single_dof_extreme_of_each_platform_is_within_stroke() {
        for p in all().iter().filter(|p| p.kind == PresetKind::Platform) {
            let config = PlatformConfig::from_toml(p.toml).expect("valid");
            let platform = crate::platform::Platform::new(&config);
            if let PlatformConfig::Centrifuge(c) = &config {
                let g = &c.centrifuge;
                let position = platform.limits.position;
                assert!(position[0] >= g.radius_max_m, "{}", p.name);
                assert!(
                    position[1] >= g.neutral_radius_m + g.radius_max_m,
                    "{}",
                    p.name
                );
                assert!(position[2] >= g.heave_travel_m, "{}", p.name);
                continue;
            }
            for dof in 0..6 {
                for sign in [-1.0, 1.0] {
                    let mut pose = [0.0; 6];
                    pose[dof] = sign * platform.limits.position[dof];
                    let legs = platform.kinematics.joints(&pose);
                    assert!(
                        platform.kinematics.is_feasible(&legs),
                        "{} dof {dof} {sign}: {legs:?}",
                        p.name
                    );
                }
            }
        }
    }

    #[test]
    fn the_fixed_base_holds_the_platform_at_neutral() {
        let cueing =
            CueingConfig::from_toml(find(PresetKind::Cueing, "fixed-base").expect("preset").toml)
                .expect("valid");
        let platform = PlatformConfig::from_toml(
            find(PresetKind::Platform, "stewart-utias")
                .expect("preset")
                .toml,
        )
        .expect("valid");
        let mut engine = crate::Engine::new(&cueing, &platform).expect("engine");
        for i in 0..2000 {
            let t = i as f64 * 0.005;
            let sample = crate::VehicleSample {
                time_s: t,
                specific_force: nalgebra::Vector3::new(3.0 * t.sin(), -2.0, -9.81 + t.cos()),
                angular_velocity: nalgebra::Vector3::new(0.3, -0.2 * t.sin(), 0.1),
                attitude: None,
                on_ground: false,
                ground_speed_m_s: 0.0,
                task_error: None,
            };
            let command = engine.step(&sample);
            assert_eq!(command.pose, [0.0; 6], "t = {t}");
            assert_eq!(command.velocity, [0.0; 6], "t = {t}");
        }
    }

    #[test]
    fn moog_stroke_is_24_inches() {
        let PlatformConfig::Hexapod(h) = PlatformConfig::from_toml(
            find(PresetKind::Platform, "moog-mb-e-6dof-24")
                .expect("preset")
                .toml,
        )
        .expect("valid") else {
            panic!("the Moog is a hexapod");
        };
        assert!((h.hexapod.leg_max_m - h.hexapod.leg_min_m - 24.0 * 0.0254).abs() < 1e-3);
    }
}
