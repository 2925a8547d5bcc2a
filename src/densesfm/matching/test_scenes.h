#pragma once
// Test-only pairs with exact ground truth: a procedural texture seen as a
// plane (homography) or as a concave two-plane corner (general F).

#include <optional>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "densesfm/synth/synthetic_scene.h"

namespace densesfm::test {

struct TestPair {
  cv::Mat a, b;  // CV_8UC3.
  // GT position in B (COLMAP px) of COLMAP pixel position xy in A.
  Eigen::Matrix3d h_left, h_right;
  double split_x = 1e9;  // A-pixels with x < split_x use h_left.
  Eigen::Vector2d Gt(const Eigen::Vector2d& xy) const {
    const Eigen::Matrix3d& h = xy.x() < split_x ? h_left : h_right;
    const Eigen::Vector3d p = h * xy.homogeneous();
    return p.hnormalized();
  }
};

// Multi-scale blurred noise, deterministic.
cv::Mat ProceduralTexture(cv::Size size, uint64_t seed, double contrast = 1.0);
// Plane: B = A warped by a homography.
TestPair MakeHomographyPair(cv::Size size, uint64_t seed);
// Camera looking into a room corner, B rotated 8 deg and translated.
TestPair MakeCornerPair(cv::Size size, uint64_t seed);
// Two 480x360 views (f = 450, noise sigma 1) of the synthetic scene, for the
// accuracy and geometry tests; callers set the arc and texture.
SyntheticSceneOptions TwoSyntheticViews();

}  // namespace densesfm::test
