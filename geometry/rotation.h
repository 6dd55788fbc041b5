#pragma once
// Rotations in the conventions of HumanML3D's common/quaternion.py, in double precision:
//   - a quaternion is (w, x, y, z), Hamilton product, active rotation of column vectors;
//   - qinv is the conjugate (the inverse of a unit quaternion), as HumanML3D's qinv;
//   - the 6D representation ("cont6d") is the first two COLUMNS of the rotation matrix,
//     [R00 R10 R20 R01 R11 R21] (quaternion_to_cont6d: cat(R[..., 0], R[..., 1])); back to a matrix
//     by Gram-Schmidt: x = normalize(c0), z = normalize(x × c1), y = z × x, R = [x y z];
//   - axis-angle is the rotation vector (axis · angle, radians).
//
// Single rotations use Eigen types (Vec3, Quat, Mat3, Vec6). The Tensor overloads apply the same
// function elementwise over any leading dims ("batched over frames and joints"): float32 in and out,
// double inside. Shapes are named by their last dim: (..., 4) quaternions, (..., 3) vectors or
// rotation vectors, (..., 3, 3) matrices, (..., 6) 6D rotations.
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

#include "tensor/tensor.h"

namespace m23::geometry {

using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Vector4d;  // (w, x, y, z)
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;

// ---- single rotations ----
inline Quat quat_identity() { return Quat(1, 0, 0, 0); }
// q * r (apply r first, then q).
Quat qmul(const Quat& q, const Quat& r);
// Conjugate (w, -x, -y, -z).
Quat qinv(const Quat& q);
Quat qnormalize(const Quat& q);
// Rotates v by the unit quaternion q (HumanML3D's qrot: v + 2 (w (u × v) + u × (u × v)), u = xyz).
Vec3 qrot(const Quat& q, const Vec3& v);
// The shortest-arc rotation taking the direction of v0 to that of v1, as HumanML3D's qbetween:
// normalize(|v0||v1| + v0·v1, v0 × v1). For opposite vectors (where HumanML3D divides 0 by 0) this
// returns the half turn about an axis perpendicular to v0; for a zero vector, the identity.
Quat qbetween(const Vec3& v0, const Vec3& v1);
// Rotation about +y by `angle` radians.
Quat quat_about_y(double angle);

// As quaternion_to_matrix (also correct for non-unit q: scaled by 2/|q|²).
Mat3 quat_to_matrix(const Quat& q);
// Unit quaternion with w >= 0 (Shepperd's method: stable for every rotation).
Quat matrix_to_quat(const Mat3& m);
Vec6 matrix_to_cont6d(const Mat3& m);
Mat3 cont6d_to_matrix(const Vec6& c);
Vec6 quat_to_cont6d(const Quat& q);
Quat cont6d_to_quat(const Vec6& c);
// Rotation vector -> unit quaternion (stable near zero, like HumanML3D's expmap_to_quaternion).
Quat axis_angle_to_quat(const Vec3& aa);
// Unit quaternion -> rotation vector with angle in [0, π].
Vec3 quat_to_axis_angle(const Quat& q);
Mat3 axis_angle_to_matrix(const Vec3& aa);
Vec3 matrix_to_axis_angle(const Mat3& m);

// ---- batched over leading dims (float32 tensors, any strides) ----
Tensor qmul(const Tensor& q, const Tensor& r);        // (..., 4), (..., 4) -> (..., 4); same shapes
Tensor qinv(const Tensor& q);                         // (..., 4) -> (..., 4)
Tensor qrot(const Tensor& q, const Tensor& v);        // (..., 4), (..., 3) -> (..., 3)
Tensor qbetween(const Tensor& v0, const Tensor& v1);  // (..., 3), (..., 3) -> (..., 4)
Tensor quat_to_matrix(const Tensor& q);               // (..., 4) -> (..., 3, 3)
Tensor matrix_to_quat(const Tensor& m);               // (..., 3, 3) -> (..., 4)
Tensor quat_to_cont6d(const Tensor& q);               // (..., 4) -> (..., 6)
Tensor cont6d_to_matrix(const Tensor& c);             // (..., 6) -> (..., 3, 3)
Tensor cont6d_to_quat(const Tensor& c);               // (..., 6) -> (..., 4)
Tensor matrix_to_cont6d(const Tensor& m);             // (..., 3, 3) -> (..., 6)
Tensor axis_angle_to_quat(const Tensor& aa);          // (..., 3) -> (..., 4)
Tensor quat_to_axis_angle(const Tensor& q);           // (..., 4) -> (..., 3)

// HumanML3D's qfix: flips signs along time so that consecutive quaternions of each joint have a
// non-negative dot product. q is (L, J, 4); returns a new tensor.
Tensor qfix(const Tensor& q);

}  // namespace m23::geometry
