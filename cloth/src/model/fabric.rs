use serde::{Deserialize, Serialize};

use crate::math::Real;

/// Physical fabric parameters. They are resolution independent: per-spring constants are derived
/// from them, the rest lengths and the particle areas, so the same values give nearly the same
/// macroscopic behaviour on a 10×10 and an 80×80 grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fabric {
    /// Areal density, kg/m². Default 0.2 (a light cotton).
    pub density: Real,
    /// In-plane stretch stiffness, N/m (force per unit strain per metre of width). Default 500.
    /// Raising it makes the cloth less extensible and the implicit solve harder.
    pub stretch: Real,
    /// In-plane shear stiffness, N/m. Default 50.
    pub shear: Real,
    /// Bending rigidity, N·m (moment per unit curvature per metre of width). Default 0.05.
    /// Raising it makes folds rounder and the cloth swing as a plate.
    pub bend: Real,
    /// Mass-proportional velocity damping, 1/s. Default 0.1; 0 is undamped.
    pub damping: Real,
    /// Coulomb friction coefficient against the ground. Default 0.5.
    pub friction: Real,
    /// Air drag on the cloth's normal velocity, kg/(m²·s). Default 0.
    pub drag: Real,
}

impl Default for Fabric {
    fn default() -> Self {
        Fabric {
            density: 0.2,
            stretch: 500.0,
            shear: 50.0,
            bend: 0.05,
            damping: 0.1,
            friction: 0.5,
            drag: 0.0,
        }
    }
}

/// Names one fabric parameter, e.g. as a free variable of a fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FabricParam {
    Density,
    Stretch,
    Shear,
    Bend,
    Damping,
    Friction,
    Drag,
}

impl FabricParam {
    /// Every parameter, in a fixed canonical order.
    pub const ALL: [FabricParam; 7] = [
        FabricParam::Density,
        FabricParam::Stretch,
        FabricParam::Shear,
        FabricParam::Bend,
        FabricParam::Damping,
        FabricParam::Friction,
        FabricParam::Drag,
    ];

    /// The parameter's name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            FabricParam::Density => "density",
            FabricParam::Stretch => "stretch",
            FabricParam::Shear => "shear",
            FabricParam::Bend => "bend",
            FabricParam::Damping => "damping",
            FabricParam::Friction => "friction",
            FabricParam::Drag => "drag",
        }
    }

    /// Parses a scene-file name.
    pub fn from_name(name: &str) -> Option<FabricParam> {
        FabricParam::ALL.into_iter().find(|p| p.name() == name)
    }
}

impl Fabric {
    /// The value of one parameter.
    pub fn get(&self, param: FabricParam) -> Real {
        match param {
            FabricParam::Density => self.density,
            FabricParam::Stretch => self.stretch,
            FabricParam::Shear => self.shear,
            FabricParam::Bend => self.bend,
            FabricParam::Damping => self.damping,
            FabricParam::Friction => self.friction,
            FabricParam::Drag => self.drag,
        }
    }

    /// Sets one parameter.
    pub fn set(&mut self, param: FabricParam, value: Real) {
        let slot = match param {
            FabricParam::Density => &mut self.density,
            FabricParam::Stretch => &mut self.stretch,
            FabricParam::Shear => &mut self.shear,
            FabricParam::Bend => &mut self.bend,
            FabricParam::Damping => &mut self.damping,
            FabricParam::Friction => &mut self.friction,
            FabricParam::Drag => &mut self.drag,
        };
        *slot = value;
    }

    /// Checks that every parameter is finite and in its physical range; names the first offender.
    pub fn validate(&self) -> Result<(), (FabricParam, &'static str)> {
        for p in FabricParam::ALL {
            let v = self.get(p);
            if !v.is_finite() {
                return Err((p, "must be finite"));
            }
            let positive = matches!(p, FabricParam::Density | FabricParam::Stretch);
            if positive && v <= 0.0 {
                return Err((p, "must be > 0"));
            }
            if v < 0.0 {
                return Err((p, "must be >= 0"));
            }
        }
        Ok(())
    }
}
