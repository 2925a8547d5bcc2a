#include "densesfm/ba/bundle_adjustment.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <set>
#include <unordered_map>
#include <vector>

#include <omp.h>

#include <Eigen/Geometry>
#include <ceres/ceres.h>
#include <fmt/format.h>

#include "densesfm/ba/reprojection_cost.h"
#include "densesfm/ba/robust_loss.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {

ceres::LossFunction* ba_internal::MakeLoss(BundleAdjustmentOptions::Loss loss, double scale) {
  using Loss = BundleAdjustmentOptions::Loss;
  switch (loss) {
    case Loss::kTrivial: return nullptr;
    case Loss::kCauchy: return new ceres::CauchyLoss(scale);
    case Loss::kHuber: return new ceres::HuberLoss(scale);
    case Loss::kSoftL1: return new ceres::SoftLOneLoss(scale);
  }
  return nullptr;
}

namespace {

// The quaternion (Eigen order x, y, z, w) then the translation.
using ba_internal::kPoseSize;
using PoseBlock = std::array<double, kPoseSize>;

PoseBlock ToPoseBlock(const Rigid3d& cam_from_world) {
  PoseBlock pose;
  std::copy_n(cam_from_world.rotation.coeffs().data(), 4, pose.begin());
  std::copy_n(cam_from_world.translation.data(), 3, pose.begin() + 4);
  return pose;
}

void FromPoseBlock(const PoseBlock& pose, Rigid3d* cam_from_world) {
  std::copy_n(pose.begin(), 4, cam_from_world->rotation.coeffs().data());
  cam_from_world->rotation.normalize();
  std::copy_n(pose.begin() + 4, 3, cam_from_world->translation.data());
}

ceres::LossFunction* MakeLoss(const BundleAdjustmentOptions& options) {
  return ba_internal::MakeLoss(options.loss, options.loss_scale);
}

double MeanError(const Reconstruction& rec, const std::vector<point3D_t>& point_ids) {
  double sum = 0.0;
  size_t count = 0;
  for (const point3D_t id : point_ids) {
    const Point3D& point = rec.GetPoint3D(id);
    for (const TrackElement& el : point.track) {
      const double error = rec.ReprojectionError(point, el);
      if (!std::isfinite(error)) continue;  // Behind the camera.
      sum += error;
      ++count;
    }
  }
  return count == 0 ? 0.0 : sum / static_cast<double>(count);
}

// Indices of the intrinsics that stay fixed.
std::vector<int> ConstantCameraParams(const BundleAdjustmentOptions& options,
                                      const Camera& camera) {
  std::vector<int> constant;
  const auto append = [&](const std::vector<int>& idxs) {
    constant.insert(constant.end(), idxs.begin(), idxs.end());
  };
  if (!options.refine_focal_length) append(camera.FocalLengthIdxs());
  if (!options.refine_principal_point) append(camera.PrincipalPointIdxs());
  if (!options.refine_extra_params) append(camera.ExtraParamsIdxs());
  std::sort(constant.begin(), constant.end());
  return constant;
}

// Intrinsics with separate fx and fy (PINHOLE, OPENCV, ...) whose focal
// length is refined as one scale, so that fy / fx stays as given: free fx and
// fy let ring-shaped scenes of mostly two-view tracks drift to absurd aspect
// ratios at unchanged reprojection error (templeSparseRing: fx 1520 -> 2440
// with fy 1534, AUC@1 100 -> 0.7). Other parameters are free unless listed as
// constant. Tangent space: the free parameters in order, then the scale.
class CoupledFocalManifold : public ceres::Manifold {
 public:
  CoupledFocalManifold(int ambient_size, int focal_x, int focal_y, const std::vector<int>& constant)
      : ambient_size_(ambient_size), focal_x_(focal_x), focal_y_(focal_y) {
    for (int k = 0; k < ambient_size; ++k) {
      if (k != focal_x && k != focal_y &&
          !std::binary_search(constant.begin(), constant.end(), k)) {
        free_.push_back(k);
      }
    }
  }
  int AmbientSize() const override { return ambient_size_; }
  int TangentSize() const override { return static_cast<int>(free_.size()) + 1; }

  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    std::copy(x, x + ambient_size_, x_plus_delta);
    for (size_t t = 0; t < free_.size(); ++t) x_plus_delta[free_[t]] += delta[t];
    const double scale = 1.0 + delta[free_.size()];
    x_plus_delta[focal_x_] = x[focal_x_] * scale;
    x_plus_delta[focal_y_] = x[focal_y_] * scale;
    return true;
  }
  bool PlusJacobian(const double* x, double* jacobian) const override {
    const int tangent = TangentSize();
    std::fill(jacobian, jacobian + ambient_size_ * tangent, 0.0);
    for (size_t t = 0; t < free_.size(); ++t)
      jacobian[free_[t] * tangent + static_cast<int>(t)] = 1.0;
    jacobian[focal_x_ * tangent + tangent - 1] = x[focal_x_];
    jacobian[focal_y_ * tangent + tangent - 1] = x[focal_y_];
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    for (size_t t = 0; t < free_.size(); ++t) y_minus_x[t] = y[free_[t]] - x[free_[t]];
    y_minus_x[free_.size()] = (y[focal_x_] - x[focal_x_]) / x[focal_x_];
    return true;
  }
  bool MinusJacobian(const double* x, double* jacobian) const override {
    std::fill(jacobian, jacobian + TangentSize() * ambient_size_, 0.0);
    for (size_t t = 0; t < free_.size(); ++t) jacobian[t * ambient_size_ + free_[t]] = 1.0;
    jacobian[free_.size() * ambient_size_ + focal_x_] = 1.0 / x[focal_x_];
    return true;
  }

 private:
  int ambient_size_;
  int focal_x_, focal_y_;
  std::vector<int> free_;
};

// (params[idx] - centre) / sigma for the principal-point entries of a camera's
// parameter block.
class PrincipalPointPrior : public ceres::CostFunction {
 public:
  PrincipalPointPrior(int num_params, std::vector<int> idxs, std::vector<double> centre,
                      double sigma)
      : num_params_(num_params), idxs_(std::move(idxs)), centre_(std::move(centre)),
        inv_sigma_(1.0 / sigma) {
    set_num_residuals(static_cast<int>(idxs_.size()));
    mutable_parameter_block_sizes()->push_back(num_params);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    for (size_t k = 0; k < idxs_.size(); ++k) {
      residuals[k] = (parameters[0][idxs_[k]] - centre_[k]) * inv_sigma_;
    }
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      std::fill(jacobians[0], jacobians[0] + idxs_.size() * num_params_, 0.0);
      for (size_t k = 0; k < idxs_.size(); ++k) {
        jacobians[0][k * num_params_ + idxs_[k]] = inv_sigma_;
      }
    }
    return true;
  }

 private:
  int num_params_;
  std::vector<int> idxs_;
  std::vector<double> centre_;
  double inv_sigma_;
};

}  // namespace

void BundleAdjustmentOptions::Check() const {
  DENSESFM_CHECK_OPTION("bundle adjustment", loss_scale > 0.0);
  DENSESFM_CHECK_OPTION("bundle adjustment", max_num_iterations >= 0);
  DENSESFM_CHECK_OPTION("bundle adjustment", function_tolerance >= 0.0);
  DENSESFM_CHECK_OPTION("bundle adjustment", gradient_tolerance >= 0.0);
  DENSESFM_CHECK_OPTION("bundle adjustment", parameter_tolerance >= 0.0);
  DENSESFM_CHECK_OPTION("bundle adjustment", principal_point_prior_px >= 0.0);
  DENSESFM_CHECK_OPTION("bundle adjustment", num_threads == -1 || num_threads >= 1);
  DENSESFM_CHECK_OPTION("bundle adjustment", dense_schur_max_threads >= 0);
  DENSESFM_CHECK_OPTION("bundle adjustment", std::isfinite(filter_max_reproj_error));
  DENSESFM_CHECK_OPTION("bundle adjustment", min_track_length >= 1);
  DENSESFM_CHECK_OPTION("bundle adjustment", max_split_cost_increase >= 0.0);
}

bool BundleAdjustmentOptions::AdjustsCameras() const {
  return refine_poses || refine_focal_length || refine_principal_point || refine_extra_params;
}

void BundleAdjustmentOptions::FixIntrinsics() {
  refine_focal_length = refine_principal_point = refine_extra_params = false;
}

void BundleAdjustmentOptions::FixCameras() {
  FixIntrinsics();
  refine_poses = false;
}

std::string BundleAdjustmentSummary::Report() const {
  return fmt::format(
      "BA: {} images, {} points, {} residuals, cost {:.6g} -> {:.6g}, mean error {:.4f} -> "
      "{:.4f} px, {} iterations in {:.3f} s ({}){}, filter removed {} observations and {} "
      "points; {}",
      num_images, num_points, num_residuals, initial_cost, final_cost, initial_mean_reproj_error,
      final_mean_reproj_error, num_iterations, solve_seconds, linear_solver,
      num_point_problems == 0
          ? std::string()
          : fmt::format(", split: cameras with {} points, then {} points-only problems "
                        "({:.3f} s){}",
                        num_joint_points, num_point_problems, points_only_seconds,
                        split_undone ? ", undone: the cost rose" : ""),
      filter.num_observations_removed, filter.num_points_removed, termination);
}

namespace {

int ThreadCount(const BundleAdjustmentOptions& options) {
  return ResolveThreadCount(options.num_threads);
}

// Settings shared by the joint problem and the points-only ones.
ceres::Solver::Options BaseSolverOptions(const BundleAdjustmentOptions& options) {
  ceres::Solver::Options solver_options;
  solver_options.max_num_iterations = options.max_num_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.num_threads = ThreadCount(options);
  solver_options.minimizer_progress_to_stdout = options.print_progress;
  solver_options.logging_type =
      options.print_progress ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  return solver_options;
}

void CheckObservation(point3D_t point_id, const TrackElement& el, const Image& image) {
  if (el.point2D_idx >= image.points2D.size()) {
    ThrowError("bundle adjustment: point {} refers to missing observation {} of image {}", point_id,
               el.point2D_idx, el.image_id);
  }
}

// The reprojection residual of one (checked) track element.
ceres::CostFunction* ObservationCost(const TrackElement& el, const Image& image,
                                     const Camera& camera) {
  return VisitCameraModel(camera.model_id, [&](auto model) {
    return ba_internal::ReprojectionCost<decltype(model)>::Create(
        image.points2D[el.point2D_idx].xy);
  });
}

// The 7-dof gauge of a similarity (see ChooseGauge).
struct Gauge {
  image_t fixed_image = kInvalidImageId;  // Whole pose constant (unless already constant).
  image_t scale_image = kInvalidImageId;  // One translation coordinate constant.
  int scale_coord = 0;
};

// Like the DFSfM refiner: the pose of one image and, for scale, one
// translation coordinate of the image farthest from it. With one constant
// image it is the fixed one; `variable_images` is sorted, so the choice is
// deterministic.
Gauge ChooseGauge(const Reconstruction& rec, const std::vector<image_t>& variable_images,
                  const std::vector<image_t>& constant_images) {
  Gauge gauge;
  double best = -1.0;
  const auto consider = [&](image_t a, image_t b) {
    const double d =
        (rec.GetImage(a).ProjectionCenter() - rec.GetImage(b).ProjectionCenter()).norm();
    if (d > best) {
      best = d;
      gauge.fixed_image = a;
      gauge.scale_image = b;
    }
  };
  if (constant_images.size() == 1) {
    for (const image_t b : variable_images) consider(constant_images[0], b);
  } else {
    for (size_t i = 0; i < variable_images.size(); ++i) {
      for (size_t j = i + 1; j < variable_images.size(); ++j) {
        consider(variable_images[i], variable_images[j]);
      }
    }
    if (gauge.fixed_image == kInvalidImageId) gauge.fixed_image = variable_images[0];
  }
  if (gauge.scale_image != kInvalidImageId) {
    // The scale acts on the baseline seen from the second camera, so fix its
    // largest coordinate.
    const Image& image1 = rec.GetImage(gauge.fixed_image);
    const Image& image2 = rec.GetImage(gauge.scale_image);
    const Eigen::Vector3d baseline =
        image2.cam_from_world.rotation * (image1.ProjectionCenter() - image2.ProjectionCenter());
    baseline.cwiseAbs().maxCoeff(&gauge.scale_coord);
  }
  return gauge;
}

// The linear solver for the problem's size (variable images and cameras,
// variable points), as COLMAP's bundle adjuster chooses it.
void ChooseLinearSolver(const BundleAdjustmentOptions& options, size_t num_variable_frames,
                        size_t num_variable_points, ceres::Solver::Options* solver_options) {
  const bool sparse_available =
      ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE);
  if (num_variable_frames == 0) {
    // Points only: the normal equations are block diagonal.
    solver_options->linear_solver_type =
        sparse_available ? ceres::SPARSE_NORMAL_CHOLESKY : ceres::CGNR;
  } else if (num_variable_frames <= 50 || num_variable_points == 0) {
    solver_options->linear_solver_type = ceres::DENSE_SCHUR;
  } else if (sparse_available && num_variable_frames <= 1000) {
    solver_options->linear_solver_type = ceres::SPARSE_SCHUR;
  } else {
    solver_options->linear_solver_type = ceres::ITERATIVE_SCHUR;
  }
  if (solver_options->linear_solver_type == ceres::ITERATIVE_SCHUR) {
    solver_options->preconditioner_type = ceres::SCHUR_JACOBI;
  }
  if (solver_options->linear_solver_type == ceres::DENSE_SCHUR &&
      options.dense_schur_max_threads > 0) {
    solver_options->num_threads =
        std::min(solver_options->num_threads, options.dense_schur_max_threads);
  }
}

// One Ceres problem over the observations of a set of points, built in
// named steps: residual blocks, pose parameterization with the gauge,
// camera parameterization, point parameterization, then the solve. It fills
// the problem-size, cost, solver and gauge fields of the summary.
class BundleProblem {
 public:
  BundleProblem(const BundleAdjustmentOptions& options, Reconstruction* rec,
                BundleAdjustmentSummary* summary)
      : options_(options), rec_(*rec), summary_(*summary), loss_(MakeLoss(options)) {
    ceres::Problem::Options problem_options;
    // One shared loss object; the problem must not delete it per residual.
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_ = std::make_unique<ceres::Problem>(problem_options);
  }

  void AddResidualBlocks(const std::vector<point3D_t>& point_ids) {
    for (const point3D_t point_id : point_ids) {
      Point3D& point = rec_.GetPoint3D(point_id);
      for (const TrackElement& el : point.track) AddObservation(point_id, el, &point);
    }
    summary_.num_points = point_ids.size();
  }

  // Unit quaternions on their manifold; constant poses and the gauge fixed.
  void ParameterizePoses() {
    for (const auto& [image_id, count] : image_residuals_) {
      if (!options_.refine_poses || options_.constant_image_ids.count(image_id) > 0) {
        problem_->SetParameterBlockConstant(poses_.at(image_id).data());
        constant_images_.push_back(image_id);
      } else {
        variable_images_.push_back(image_id);
      }
    }
    std::sort(variable_images_.begin(), variable_images_.end());  // Deterministic gauge.
    const std::unordered_map<image_t, int> fixed_translation_coord = FixGauge();
    for (const auto& [image_id, count] : image_residuals_) {
      double* pose = poses_.at(image_id).data();
      const auto fixed = fixed_translation_coord.find(image_id);
      if (fixed == fixed_translation_coord.end()) {
        problem_->SetManifold(pose, new ceres::ProductManifold(ceres::EigenQuaternionManifold{},
                                                               ceres::EuclideanManifold<3>{}));
      } else {
        problem_->SetManifold(
            pose, new ceres::ProductManifold(ceres::EigenQuaternionManifold{},
                                             ceres::SubsetManifold(3, {fixed->second})));
      }
    }
  }

  // Intrinsics: all, none or a subset fixed; a coupled focal length where fx
  // and fy are separate; the principal point prior.
  void ParameterizeCameras() {
    for (const auto& [camera_id, used] : cameras_used_) {
      Camera& camera = rec_.GetCamera(camera_id);
      const std::vector<int> constant = ConstantCameraParams(options_, camera);
      SetCameraManifold(constant, &camera);
      const std::vector<int> principal = camera.PrincipalPointIdxs();
      if (options_.refine_principal_point && options_.principal_point_prior_px > 0.0 &&
          principal.size() == 2 && constant.size() < camera.params.size()) {
        problem_->AddResidualBlock(
            new PrincipalPointPrior(
                static_cast<int>(camera.params.size()), principal,
                {0.5 * static_cast<double>(camera.width), 0.5 * static_cast<double>(camera.height)},
                options_.principal_point_prior_px),
            nullptr, camera.params.data());
      }
    }
  }

  void ParameterizePoints(const std::vector<point3D_t>& point_ids) {
    for (const point3D_t point_id : point_ids) {
      if (!options_.refine_points || options_.constant_point_ids.count(point_id) > 0) {
        problem_->SetParameterBlockConstant(rec_.GetPoint3D(point_id).xyz.data());
      } else {
        ++num_variable_points_;
      }
    }
  }

  ceres::Solver::Options CreateSolverOptions() const {
    ceres::Solver::Options solver_options = BaseSolverOptions(options_);
    ChooseLinearSolver(options_, NumVariableFrames(), num_variable_points_, &solver_options);
    return solver_options;
  }

  // Solves (when anything is variable) and writes the poses back.
  void Solve(const ceres::Solver::Options& solver_options) {
    summary_.linear_solver = ceres::LinearSolverTypeToString(solver_options.linear_solver_type);
    if (summary_.num_residuals == 0 || (NumVariableFrames() == 0 && num_variable_points_ == 0)) {
      summary_.termination = "nothing to optimise";
      summary_.converged = true;
      return;
    }
    std::string error;
    if (!solver_options.IsValid(&error)) ThrowError("bundle adjustment: {}", error);
    ceres::Solver::Summary ceres_summary;
    ceres::Solve(solver_options, problem_.get(), &ceres_summary);
    summary_.initial_cost = ceres_summary.initial_cost;
    summary_.final_cost = ceres_summary.final_cost;
    summary_.num_iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
    summary_.solve_seconds = ceres_summary.total_time_in_seconds;
    summary_.termination =
        fmt::format("{}: {}", ceres::TerminationTypeToString(ceres_summary.termination_type),
                    ceres_summary.message);
    summary_.converged = ceres_summary.termination_type == ceres::CONVERGENCE;
    for (const auto& [image_id, count] : image_residuals_) {
      FromPoseBlock(poses_.at(image_id), &rec_.GetImage(image_id).cam_from_world);
    }
  }

  // The images that received residuals.
  std::set<image_t> Images() const {
    std::set<image_t> images;
    for (const auto& [image_id, count] : image_residuals_) images.insert(image_id);
    return images;
  }

 private:
  void AddObservation(point3D_t point_id, const TrackElement& el, Point3D* point) {
    Image& image = rec_.GetImage(el.image_id);
    Camera& camera = rec_.GetCamera(image.camera_id);
    CheckObservation(point_id, el, image);
    if (!camera.VerifyParams()) {
      ThrowError("bundle adjustment: camera {} has invalid parameters", camera.camera_id);
    }
    if (image_residuals_.count(el.image_id) == 0) {
      image.cam_from_world.rotation.normalize();
      poses_.emplace(el.image_id, ToPoseBlock(image.cam_from_world));
    }
    // A point behind the camera has no meaningful residual (and z = 0 would
    // poison the cost); the filter removes such observations afterwards.
    if (!((image.cam_from_world * point->xyz).z() > 0.0)) {
      ++summary_.num_skipped_behind;
      return;
    }
    problem_->AddResidualBlock(ObservationCost(el, image, camera), loss_.get(),
                               poses_.at(el.image_id).data(), point->xyz.data(),
                               camera.params.data());
    ++image_residuals_[el.image_id];
    cameras_used_[image.camera_id] = true;
    ++summary_.num_residuals;
  }

  // Fixes the gauge when the points are free and fewer than two poses are
  // constant; returns the image whose translation coordinate holds the scale.
  std::unordered_map<image_t, int> FixGauge() {
    std::unordered_map<image_t, int> fixed_translation_coord;
    const bool points_free = options_.refine_points && options_.constant_point_ids.empty();
    if (!options_.refine_poses || !points_free || constant_images_.size() >= 2 ||
        variable_images_.empty()) {
      return fixed_translation_coord;
    }
    const Gauge gauge = ChooseGauge(rec_, variable_images_, constant_images_);
    if (constant_images_.size() != 1) {
      problem_->SetParameterBlockConstant(poses_.at(gauge.fixed_image).data());
      std::erase(variable_images_, gauge.fixed_image);
    }
    summary_.gauge_image_id1 = gauge.fixed_image;
    if (gauge.scale_image != kInvalidImageId) {
      fixed_translation_coord[gauge.scale_image] = gauge.scale_coord;
      summary_.gauge_image_id2 = gauge.scale_image;
      summary_.gauge_translation_coord = gauge.scale_coord;
    }
    return fixed_translation_coord;
  }

  void SetCameraManifold(const std::vector<int>& constant, Camera* camera) {
    const std::vector<int> focal = camera->FocalLengthIdxs();
    const int size = static_cast<int>(camera->params.size());
    if (constant.size() == camera->params.size()) {
      problem_->SetParameterBlockConstant(camera->params.data());
      return;
    }
    ++num_variable_cameras_;
    if (options_.refine_focal_length && !options_.refine_aspect_ratio && focal.size() == 2 &&
        camera->params[static_cast<size_t>(focal[0])] > 0.0) {
      problem_->SetManifold(camera->params.data(),
                            new CoupledFocalManifold(size, focal[0], focal[1], constant));
    } else if (!constant.empty()) {
      problem_->SetManifold(camera->params.data(), new ceres::SubsetManifold(size, constant));
    }
  }

  size_t NumVariableFrames() const { return variable_images_.size() + num_variable_cameras_; }

  const BundleAdjustmentOptions& options_;
  Reconstruction& rec_;
  BundleAdjustmentSummary& summary_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::unique_ptr<ceres::Problem> problem_;  // After loss_: destroyed before it.
  std::unordered_map<image_t, size_t> image_residuals_;
  // Node-based: the blocks keep their addresses while images are added.
  std::unordered_map<image_t, PoseBlock> poses_;
  std::unordered_map<camera_t, bool> cameras_used_;
  std::vector<image_t> variable_images_, constant_images_;
  size_t num_variable_cameras_ = 0;
  size_t num_variable_points_ = 0;
};

// One Ceres problem over the observations of `point_ids` (see BundleProblem);
// returns the images that received residuals.
std::set<image_t> SolveProblem(const BundleAdjustmentOptions& options,
                               const std::vector<point3D_t>& point_ids, Reconstruction* rec,
                               BundleAdjustmentSummary* summary) {
  BundleProblem problem(options, rec, summary);
  problem.AddResidualBlocks(point_ids);
  problem.ParameterizePoses();
  problem.ParameterizeCameras();
  problem.ParameterizePoints(point_ids);
  problem.Solve(problem.CreateSolverOptions());
  return problem.Images();
}

// Robust cost 0.5 * sum rho(|r|^2) of the observations of `point_ids` at the
// current parameters, as Ceres would report it (points behind a camera have
// no residual). The split solve needs it: the points-only problems start
// after the joint problem moved the cameras, so their initial costs are not
// the cost the bundle adjustment started from.
double EvaluateCost(const BundleAdjustmentOptions& options, const std::vector<point3D_t>& point_ids,
                    const Reconstruction& rec) {
  const std::unique_ptr<ceres::LossFunction> loss(MakeLoss(options));
  const int num_threads = ThreadCount(options);
  std::vector<double> partial(static_cast<size_t>(num_threads), 0.0);
#pragma omp parallel for schedule(static) num_threads(num_threads)
  for (size_t k = 0; k < point_ids.size(); ++k) {
    // Constant points get no points-only problem, so no cost either.
    if (options.constant_point_ids.count(point_ids[k]) > 0) continue;
    const Point3D& point = rec.GetPoint3D(point_ids[k]);
    double point_cost = 0.0;
    for (const TrackElement& el : point.track) {
      const Image& image = rec.GetImage(el.image_id);
      if (!((image.cam_from_world * point.xyz).z() > 0.0)) continue;
      const Camera& camera = rec.CameraOf(image);
      const PoseBlock pose = ToPoseBlock(image.cam_from_world);
      const std::unique_ptr<ceres::CostFunction> cost(ObservationCost(el, image, camera));
      const double* parameters[] = {pose.data(), point.xyz.data(), camera.params.data()};
      std::array<double, 2> residual{};
      if (!cost->Evaluate(parameters, residual.data(), nullptr)) continue;
      const double squared = residual[0] * residual[0] + residual[1] * residual[1];
      std::array<double, 3> rho{squared, 1.0, 0.0};
      if (loss) loss->Evaluate(squared, rho.data());
      point_cost += 0.5 * rho[0];
    }
    partial[static_cast<size_t>(omp_get_thread_num())] += point_cost;
  }
  double total = 0.0;
  for (const double value : partial) total += value;
  return total;
}

size_t CountObservations(const Reconstruction& rec, const std::vector<point3D_t>& point_ids) {
  size_t count = 0;
  for (const point3D_t id : point_ids) count += rec.GetPoint3D(id).track.size();
  return count;
}

// Points-only (cameras fixed): every point is its own 3-parameter problem.
// Solving them one by one lets each stop when it converges, instead of a
// 200k-residual problem iterating until its worst point does (Herz-Jesus
// refinement: 12.6 s of a 19 s BA round went to the chunked points-only
// problems). Poses and intrinsics are copied per thread and held constant,
// so the threads share nothing they write. The result does not depend on
// the thread count.
void SolvePointsIndependently(const BundleAdjustmentOptions& options,
                              const std::vector<point3D_t>& point_ids, Reconstruction* rec,
                              std::set<image_t>* images, BundleAdjustmentSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<ceres::LossFunction> loss(MakeLoss(options));
  ceres::Solver::Options solver_options = BaseSolverOptions(options);
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.num_threads = 1;
  solver_options.minimizer_progress_to_stdout = false;  // Per point would flood the log.
  solver_options.logging_type = ceres::SILENT;
  const int num_threads = ThreadCount(options);
  struct ThreadState {
    std::unordered_map<image_t, PoseBlock> poses;
    std::unordered_map<camera_t, std::vector<double>> cameras;
    std::set<image_t> images;
    size_t residuals = 0, skipped_behind = 0, solved = 0, not_converged = 0;
    double initial_cost = 0.0, final_cost = 0.0;
    std::string termination;  // Of the first point that did not converge.
  };
  std::vector<ThreadState> states(static_cast<size_t>(num_threads));
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 256) num_threads(num_threads)
  for (size_t k = 0; k < point_ids.size(); ++k) {
    ThreadState& state = states[static_cast<size_t>(omp_get_thread_num())];
    if (options.constant_point_ids.count(point_ids[k]) > 0) continue;
    try {
      Point3D& point = rec->GetPoint3D(point_ids[k]);
      ceres::Problem::Options problem_options;
      problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
      ceres::Problem problem(problem_options);
      size_t residuals = 0;
      for (const TrackElement& el : point.track) {
        const Image& image = rec->GetImage(el.image_id);
        CheckObservation(point_ids[k], el, image);
        if (!((image.cam_from_world * point.xyz).z() > 0.0)) {
          ++state.skipped_behind;
          continue;
        }
        auto pose = state.poses.find(el.image_id);
        if (pose == state.poses.end()) {
          pose = state.poses.emplace(el.image_id, ToPoseBlock(image.cam_from_world)).first;
        }
        const Camera& camera = rec->CameraOf(image);
        auto params = state.cameras.find(camera.camera_id);
        if (params == state.cameras.end()) {
          params = state.cameras.emplace(camera.camera_id, camera.params).first;
        }
        problem.AddResidualBlock(ObservationCost(el, image, camera), loss.get(),
                                 pose->second.data(), point.xyz.data(), params->second.data());
        problem.SetParameterBlockConstant(pose->second.data());
        problem.SetParameterBlockConstant(params->second.data());
        state.images.insert(el.image_id);
        ++residuals;
      }
      if (residuals == 0) continue;
      state.residuals += residuals;
      ceres::Solver::Summary ceres_summary;
      ceres::Solve(solver_options, &problem, &ceres_summary);
      state.initial_cost += ceres_summary.initial_cost;
      state.final_cost += ceres_summary.final_cost;
      ++state.solved;
      if (ceres_summary.termination_type != ceres::CONVERGENCE && state.not_converged++ == 0) {
        state.termination =
            fmt::format("{}: {}", ceres::TerminationTypeToString(ceres_summary.termination_type),
                        ceres_summary.message);
      }
    } catch (...) {
#pragma omp critical(densesfm_ba_points_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  size_t not_converged = 0;
  std::string termination;
  for (ThreadState& state : states) {
    images->merge(state.images);
    summary->num_residuals += state.residuals;
    summary->num_skipped_behind += state.skipped_behind;
    summary->initial_cost += state.initial_cost;
    summary->final_cost += state.final_cost;
    summary->num_point_problems += static_cast<int>(state.solved);
    if (state.not_converged > 0 && not_converged == 0) termination = state.termination;
    not_converged += state.not_converged;
  }
  if (not_converged > 0) {
    summary->converged = false;
    summary->termination += fmt::format("; {} of {} points-only problems did not converge ({})",
                                        not_converged, summary->num_point_problems, termination);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary->solve_seconds += seconds;
  summary->points_only_seconds += seconds;
}

// Cameras, poses and points of a model, to undo a split solve.
class ParameterSnapshot {
 public:
  ParameterSnapshot(const Reconstruction& rec, const std::vector<point3D_t>& point_ids) {
    for (const auto& [camera_id, camera] : rec.Cameras())
      cameras_.emplace_back(camera_id, camera.params);
    for (const auto& [image_id, image] : rec.Images())
      poses_.emplace_back(image_id, image.cam_from_world);
    points_.reserve(point_ids.size());
    for (const point3D_t point_id : point_ids) {
      points_.emplace_back(point_id, rec.GetPoint3D(point_id).xyz);
    }
  }

  void Restore(Reconstruction* rec) const {
    for (const auto& [camera_id, params] : cameras_) rec->GetCamera(camera_id).params = params;
    for (const auto& [image_id, pose] : poses_) rec->GetImage(image_id).cam_from_world = pose;
    for (const auto& [point_id, xyz] : points_) rec->GetPoint3D(point_id).xyz = xyz;
  }

 private:
  std::vector<std::pair<camera_t, std::vector<double>>> cameras_;
  std::vector<std::pair<image_t, Rigid3d>> poses_;
  std::vector<std::pair<point3D_t, Eigen::Vector3d>> points_;
};

// Cameras adjusted jointly with an evenly spread subset of the points, then
// the remaining points solved one by one against them; undone when the total
// cost rises (BundleAdjustmentOptions::max_split_cost_increase).
std::set<image_t> SolveSplitProblem(const BundleAdjustmentOptions& options,
                                    const std::vector<point3D_t>& point_ids,
                                    size_t num_observations, Reconstruction* rec,
                                    BundleAdjustmentSummary* summary) {
  const size_t stride =
      (num_observations + options.max_problem_observations - 1) / options.max_problem_observations;
  std::vector<point3D_t> joint, rest;
  for (size_t k = 0; k < point_ids.size(); ++k) {
    (k % stride == 0 ? joint : rest).push_back(point_ids[k]);
  }
  const ParameterSnapshot before(*rec, point_ids);
  const double rest_initial_cost = EvaluateCost(options, rest, *rec);
  std::set<image_t> images = SolveProblem(options, joint, rec, summary);
  summary->num_joint_points = joint.size();
  summary->initial_cost += rest_initial_cost;
  const double initial_cost = summary->initial_cost;
  if (options.refine_points) {
    SolvePointsIndependently(options, rest, rec, &images, summary);
  } else {
    summary->final_cost += EvaluateCost(options, rest, *rec);
  }
  // The points-only problems start after the joint one moved the cameras;
  // the cost the adjustment started from was taken before.
  summary->initial_cost = initial_cost;
  if (summary->final_cost > initial_cost * (1.0 + options.max_split_cost_increase)) {
    before.Restore(rec);
    summary->split_undone = true;
    summary->converged = false;
  }
  return images;
}

}  // namespace

BundleAdjustmentSummary RunBundleAdjustment(const BundleAdjustmentOptions& options,
                                            Reconstruction* rec) {
  options.Check();
  if (rec == nullptr) ThrowError("bundle adjustment: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  BundleAdjustmentSummary summary;
  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : rec->Points3D()) {
    if (static_cast<int>(point.track.size()) >= options.min_track_length) {
      point_ids.push_back(point_id);
    }
  }
  summary.initial_mean_reproj_error = MeanError(*rec, point_ids);

  const size_t budget = options.max_problem_observations;
  const size_t num_observations = CountObservations(*rec, point_ids);
  std::set<image_t> images;
  if (budget == 0 || num_observations <= budget) {
    images = SolveProblem(options, point_ids, rec, &summary);
  } else {
    // Too large for one problem (Ceres needs about 1 KB per observation).
    // With the cameras fixed, points are independent, so solving them one by
    // one is exact; otherwise the cameras are adjusted with a subset of them.
    std::sort(point_ids.begin(), point_ids.end());  // A split independent of hashing.
    if (options.AdjustsCameras()) {
      images = SolveSplitProblem(options, point_ids, num_observations, rec, &summary);
    } else {
      summary.converged = true;
      summary.linear_solver = "DENSE_QR per point";
      summary.termination = "CONVERGENCE: points only";
      if (options.refine_points) {
        SolvePointsIndependently(options, point_ids, rec, &images, &summary);
      }
    }
    summary.num_points = point_ids.size();
  }
  summary.num_images = images.size();
  summary.final_mean_reproj_error = MeanError(*rec, point_ids);

  if (options.filter_max_reproj_error > 0.0) {
    summary.filter =
        FilterObservations(rec, options.filter_max_reproj_error, options.min_track_length);
  }
  rec->UpdatePoint3DErrors();
  summary.total_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

FilterSummary FilterObservations(Reconstruction* rec, double max_reproj_error_px,
                                 int min_track_length) {
  FilterSummary summary;
  const size_t min_length = static_cast<size_t>(std::max(2, min_track_length));
  std::vector<TrackElement> to_remove;
  std::vector<point3D_t> short_points;
  for (const auto& [point_id, point] : rec->Points3D()) {
    to_remove.clear();
    for (const TrackElement& el : point.track) {
      // Behind the camera gives +inf, which fails the test as NaN would.
      const double error = rec->ReprojectionError(point, el);
      if (!(error <= max_reproj_error_px)) to_remove.push_back(el);
    }
    for (const TrackElement& el : to_remove) {
      rec->DeleteObservation(el.image_id, el.point2D_idx, /*delete_short_tracks=*/false);
    }
    summary.num_observations_removed += to_remove.size();
    if (point.track.size() < min_length) short_points.push_back(point_id);
  }
  for (const point3D_t point_id : short_points) {
    summary.num_observations_removed += rec->GetPoint3D(point_id).track.size();
    rec->DeletePoint3D(point_id);
    ++summary.num_points_removed;
  }
  return summary;
}

}  // namespace densesfm
