//! Scalar and vector aliases used across the crate.

/// The scalar type of every physical quantity.
pub type Real = f64;
/// A 3-vector (positions, velocities, forces) in world or camera coordinates.
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3×3 matrix (camera intrinsics, rotations, spring Jacobian blocks).
pub type Mat3 = nalgebra::Matrix3<Real>;
/// A point in image coordinates (pixels, x right, y down).
pub type Point2 = nalgebra::Point2<Real>;
