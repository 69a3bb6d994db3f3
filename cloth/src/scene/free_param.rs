use crate::math::Real;
use crate::model::FabricParam;

/// A fabric parameter the fit searches, with its bounds (`min < max`, both finite, and
/// `min > 0` when `log`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeParam {
    pub param: FabricParam,
    pub min: Real,
    pub max: Real,
    /// Search in log space: suits parameters spanning decades (stiffnesses).
    pub log: bool,
}
