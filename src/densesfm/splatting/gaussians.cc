#include "densesfm/splatting/gaussians.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include <nanoflann.hpp>

#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {

template <typename T>
void GaussiansT<T>::Reserve(size_t n) {
  mean.reserve(3 * n);
  log_scale.reserve(3 * n);
  quat.reserve(4 * n);
  opacity_logit.reserve(n);
  sh.reserve(static_cast<size_t>(sh_stride()) * n);
}

template <typename T>
void GaussiansT<T>::Append(const T* xyz, const T* log_s, const T* q, T logit, const T* sh_values) {
  mean.insert(mean.end(), xyz, xyz + 3);
  log_scale.insert(log_scale.end(), log_s, log_s + 3);
  quat.insert(quat.end(), q, q + 4);
  opacity_logit.push_back(logit);
  const int stride = sh_stride();
  if (sh_values != nullptr) {
    sh.insert(sh.end(), sh_values, sh_values + stride);
  } else {
    sh.insert(sh.end(), static_cast<size_t>(stride), T(0));
  }
}

template <typename T>
void GaussiansT<T>::Filter(const std::vector<char>& keep) {
  const int stride = sh_stride();
  size_t out = 0;
  for (size_t i = 0; i < size(); ++i) {
    if (!keep[i] && i >= num_fixed) continue;
    if (out != i) {
      std::copy_n(&mean[3 * i], 3, &mean[3 * out]);
      std::copy_n(&log_scale[3 * i], 3, &log_scale[3 * out]);
      std::copy_n(&quat[4 * i], 4, &quat[4 * out]);
      opacity_logit[out] = opacity_logit[i];
      std::copy_n(&sh[stride * i], stride, &sh[stride * out]);
    }
    ++out;
  }
  mean.resize(3 * out);
  log_scale.resize(3 * out);
  quat.resize(4 * out);
  opacity_logit.resize(out);
  sh.resize(static_cast<size_t>(stride) * out);
}

template <typename T>
template <typename U>
GaussiansT<U> GaussiansT<T>::Cast() const {
  GaussiansT<U> out;
  out.num_fixed = num_fixed;
  out.sh_degree = sh_degree;
  out.mean.assign(mean.begin(), mean.end());
  out.log_scale.assign(log_scale.begin(), log_scale.end());
  out.quat.assign(quat.begin(), quat.end());
  out.opacity_logit.assign(opacity_logit.begin(), opacity_logit.end());
  out.sh.assign(sh.begin(), sh.end());
  return out;
}

template struct GaussiansT<float>;
template struct GaussiansT<double>;
template GaussiansT<double> GaussiansT<float>::Cast<double>() const;
template GaussiansT<float> GaussiansT<double>::Cast<float>() const;

Gaussians SfmGaussiansFromReconstruction(const Reconstruction& reconstruction, int sh_degree,
                                         SfmGaussianInfo* info) {
  if (sh_degree < 0 || sh_degree > 1) ThrowError("splatting: SH degree {} unsupported", sh_degree);
  Gaussians g;
  g.sh_degree = sh_degree;
  g.Reserve(reconstruction.Points3D().size());
  if (info != nullptr) info->point_ids.clear();
  const float identity[4] = {1, 0, 0, 0};
  std::vector<float> sh(static_cast<size_t>(g.sh_stride()), 0.0f);
  for (const auto& [point_id, point] : reconstruction.Points3D()) {
    double best_depth = -1.0, best_focal = 1.0;
    for (const TrackElement& el : point.track) {
      const Image& image = reconstruction.GetImage(el.image_id);
      const double depth = (image.cam_from_world * point.xyz).z();
      if (depth > best_depth) {
        best_depth = depth;
        best_focal = reconstruction.CameraOf(image).MeanFocalLength();
      }
    }
    if (best_depth <= 0.0) continue;
    const float xyz[3] = {static_cast<float>(point.xyz.x()), static_cast<float>(point.xyz.y()),
                          static_cast<float>(point.xyz.z())};
    const float ls = static_cast<float>(std::log(best_depth / best_focal));
    const float log_s[3] = {ls, ls, ls};
    for (int c = 0; c < 3; ++c) {
      sh[c] = static_cast<float>((point.color[c] / 255.0 - 0.5) / kShC0);
    }
    g.Append(xyz, log_s, identity, static_cast<float>(Logit(0.99)), sh.data());
    if (info != nullptr) info->point_ids.push_back(point_id);
  }
  g.num_fixed = g.size();
  return g;
}

namespace {

struct CloudAdaptor {
  const std::vector<Eigen::Vector3f>& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t idx, size_t dim) const { return pts[idx][static_cast<int>(dim)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using KdTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>,
                                        CloudAdaptor, 3, size_t>;

}  // namespace

std::vector<double> MeanKnnSquaredDistance(const std::vector<Eigen::Vector3f>& points, int k,
                                           bool exclude_self,
                                           std::vector<std::vector<size_t>>* neighbours) {
  std::vector<double> result(points.size(), 0.0);
  if (neighbours != nullptr) neighbours->assign(points.size(), {});
  if (points.size() < 2) return result;
  CloudAdaptor adaptor{points};
  KdTree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  const size_t want = static_cast<size_t>(k) + (exclude_self ? 1 : 0);
#pragma omp parallel for schedule(dynamic, 256) if (raster_internal::WorthParallel(points.size()))
  for (size_t i = 0; i < points.size(); ++i) {
    std::vector<size_t> idx(want);
    std::vector<float> d2(want);
    const size_t found = tree.knnSearch(points[i].data(), want, idx.data(), d2.data());
    double sum = 0.0;
    int count = 0;
    for (size_t j = 0; j < found && count < k; ++j) {
      if (exclude_self && idx[j] == i) continue;
      sum += d2[j];
      ++count;
      if (neighbours != nullptr) (*neighbours)[i].push_back(idx[j]);
    }
    result[i] = count > 0 ? sum / count : 0.0;
  }
  return result;
}

void AppendTrainableGaussians(const std::vector<Eigen::Vector3d>& points,
                              const std::vector<Vector3ub>& colors, double opacity,
                              Gaussians* gaussians) {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(points.size());
  for (const auto& p : points) pts.push_back(p.cast<float>());
  const std::vector<double> d2 = MeanKnnSquaredDistance(pts, 3, true, nullptr);
  const float identity[4] = {1, 0, 0, 0};
  std::vector<float> sh(static_cast<size_t>(gaussians->sh_stride()), 0.0f);
  gaussians->Reserve(gaussians->size() + points.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    // A floor keeps duplicate points from getting a zero (log -inf) scale.
    const float ls = static_cast<float>(0.5 * std::log(std::max(d2[i], 1e-14)));
    const float log_s[3] = {ls, ls, ls};
    for (int c = 0; c < 3; ++c) {
      const double rgb = i < colors.size() ? colors[i][c] / 255.0 : 0.5;
      sh[c] = static_cast<float>((rgb - 0.5) / kShC0);
    }
    gaussians->Append(pts[i].data(), log_s, identity, static_cast<float>(Logit(opacity)),
                      sh.data());
  }
}

void WriteGaussiansPly(const std::filesystem::path& path, const Gaussians& g, bool include_fixed) {
  const int num_coeffs = NumShCoeffs(g.sh_degree);
  const int num_rest = 3 * (num_coeffs - 1);
  const size_t begin = include_fixed ? 0 : g.num_fixed;
  std::string header = "ply\nformat binary_little_endian 1.0\n";
  header += fmt::format("element vertex {}\n", g.size() - begin);
  for (const char* name : {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"}) {
    header += fmt::format("property float {}\n", name);
  }
  for (int i = 0; i < num_rest; ++i) header += fmt::format("property float f_rest_{}\n", i);
  for (const char* name :
       {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) {
    header += fmt::format("property float {}\n", name);
  }
  header += "end_header\n";
  const int stride = g.sh_stride();
  const int floats_per_vertex = 9 + num_rest + 8;
  std::vector<float> row(static_cast<size_t>(floats_per_vertex));
  std::string body;
  body.reserve((g.size() - begin) * row.size() * sizeof(float));
  const float fixed_logit = static_cast<float>(Logit(0.99));
  for (size_t i = begin; i < g.size(); ++i) {
    size_t k = 0;
    for (int j = 0; j < 3; ++j) row[k++] = g.mean[3 * i + j];
    for (int j = 0; j < 3; ++j) row[k++] = 0.0f;
    for (int c = 0; c < 3; ++c) row[k++] = g.sh[stride * i + c];
    // 3DGS stores the rest bands channel-major: all red coefficients first.
    for (int c = 0; c < 3; ++c) {
      for (int m = 1; m < num_coeffs; ++m) row[k++] = g.sh[stride * i + 3 * m + c];
    }
    row[k++] = i < g.num_fixed ? fixed_logit : g.opacity_logit[i];
    for (int j = 0; j < 3; ++j) row[k++] = g.log_scale[3 * i + j];
    for (int j = 0; j < 4; ++j) row[k++] = g.quat[4 * i + j];
    // PLY binary little-endian: this code only targets little-endian hosts.
    body.append(reinterpret_cast<const char*>(row.data()), row.size() * sizeof(float));
  }
  WriteFileAtomically(path, header + body);
}

}  // namespace densesfm
