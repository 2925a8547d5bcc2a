#pragma once
// Camera models with COLMAP 3.8 ids, names and parameter order. Projection is
// templated so Ceres can differentiate it (BA) and plain double code can call
// it. Convention: (u, v) = (X/Z, Y/Z) are normalised camera coordinates, and
// pixel coordinates put the centre of the top-left pixel at (0.5, 0.5).

#include <array>
#include <cmath>
#include <string>
#include <string_view>

#include "densesfm/util/error.h"

namespace densesfm {

enum class CameraModelId : int {
  kInvalid = -1,
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
  kOpenCVFisheye = 5,
  kFullOpenCV = 6,
};

namespace camera_model_detail {

template <typename T>
T Sqrt(const T& x) {
  using std::sqrt;
  return sqrt(x);
}
template <typename T>
T Atan(const T& x) {
  using std::atan;
  return atan(x);
}

// Radial + tangential (Brown-Conrady) distortion as in OpenCV and COLMAP.
template <typename T>
void OpenCVDistortion(const T* extra, T u, T v, T* du, T* dv) {
  const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
  const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
  const T radial = k1 * r2 + k2 * r2 * r2;
  *du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
  *dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
}

}  // namespace camera_model_detail

// Each model: Distortion(extra, u, v, du, dv) adds to normalised coordinates;
// the focal/principal-point layout is described by the index arrays.
struct SimplePinholeModel {
  static constexpr CameraModelId kId = CameraModelId::kSimplePinhole;
  static constexpr std::string_view kName = "SIMPLE_PINHOLE";
  static constexpr std::string_view kParamsInfo = "f, cx, cy";
  static constexpr int kNumParams = 3;
  static constexpr std::array<int, 1> kFocalIdxs{0};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{1, 2};
  static constexpr std::array<int, 0> kExtraIdxs{};
  template <typename T>
  static void Distortion(const T*, T, T, T* du, T* dv) {
    *du = T(0);
    *dv = T(0);
  }
};

struct PinholeModel {
  static constexpr CameraModelId kId = CameraModelId::kPinhole;
  static constexpr std::string_view kName = "PINHOLE";
  static constexpr std::string_view kParamsInfo = "fx, fy, cx, cy";
  static constexpr int kNumParams = 4;
  static constexpr std::array<int, 2> kFocalIdxs{0, 1};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{2, 3};
  static constexpr std::array<int, 0> kExtraIdxs{};
  template <typename T>
  static void Distortion(const T*, T, T, T* du, T* dv) {
    *du = T(0);
    *dv = T(0);
  }
};

struct SimpleRadialModel {
  static constexpr CameraModelId kId = CameraModelId::kSimpleRadial;
  static constexpr std::string_view kName = "SIMPLE_RADIAL";
  static constexpr std::string_view kParamsInfo = "f, cx, cy, k";
  static constexpr int kNumParams = 4;
  static constexpr std::array<int, 1> kFocalIdxs{0};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{1, 2};
  static constexpr std::array<int, 1> kExtraIdxs{3};
  template <typename T>
  static void Distortion(const T* extra, T u, T v, T* du, T* dv) {
    const T radial = extra[0] * (u * u + v * v);
    *du = u * radial;
    *dv = v * radial;
  }
};

struct RadialModel {
  static constexpr CameraModelId kId = CameraModelId::kRadial;
  static constexpr std::string_view kName = "RADIAL";
  static constexpr std::string_view kParamsInfo = "f, cx, cy, k1, k2";
  static constexpr int kNumParams = 5;
  static constexpr std::array<int, 1> kFocalIdxs{0};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{1, 2};
  static constexpr std::array<int, 2> kExtraIdxs{3, 4};
  template <typename T>
  static void Distortion(const T* extra, T u, T v, T* du, T* dv) {
    const T r2 = u * u + v * v;
    const T radial = extra[0] * r2 + extra[1] * r2 * r2;
    *du = u * radial;
    *dv = v * radial;
  }
};

struct OpenCVModel {
  static constexpr CameraModelId kId = CameraModelId::kOpenCV;
  static constexpr std::string_view kName = "OPENCV";
  static constexpr std::string_view kParamsInfo = "fx, fy, cx, cy, k1, k2, p1, p2";
  static constexpr int kNumParams = 8;
  static constexpr std::array<int, 2> kFocalIdxs{0, 1};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{2, 3};
  static constexpr std::array<int, 4> kExtraIdxs{4, 5, 6, 7};
  template <typename T>
  static void Distortion(const T* extra, T u, T v, T* du, T* dv) {
    camera_model_detail::OpenCVDistortion(extra, u, v, du, dv);
  }
};

struct OpenCVFisheyeModel {
  static constexpr CameraModelId kId = CameraModelId::kOpenCVFisheye;
  static constexpr std::string_view kName = "OPENCV_FISHEYE";
  static constexpr std::string_view kParamsInfo = "fx, fy, cx, cy, k1, k2, k3, k4";
  static constexpr int kNumParams = 8;
  static constexpr std::array<int, 2> kFocalIdxs{0, 1};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{2, 3};
  static constexpr std::array<int, 4> kExtraIdxs{4, 5, 6, 7};
  template <typename T>
  static void Distortion(const T* extra, T u, T v, T* du, T* dv) {
    const T r2 = u * u + v * v;
    if (r2 < T(1e-16)) {  // The limit at the optical axis is the identity.
      *du = T(0);
      *dv = T(0);
      return;
    }
    const T r = camera_model_detail::Sqrt(r2);
    const T theta = camera_model_detail::Atan(r);
    const T t2 = theta * theta;
    const T thetad =
        theta * (T(1) + t2 * (extra[0] + t2 * (extra[1] + t2 * (extra[2] + t2 * extra[3]))));
    const T scale = thetad / r - T(1);
    *du = u * scale;
    *dv = v * scale;
  }
};

struct FullOpenCVModel {
  static constexpr CameraModelId kId = CameraModelId::kFullOpenCV;
  static constexpr std::string_view kName = "FULL_OPENCV";
  static constexpr std::string_view kParamsInfo = "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6";
  static constexpr int kNumParams = 12;
  static constexpr std::array<int, 2> kFocalIdxs{0, 1};
  static constexpr std::array<int, 2> kPrincipalPointIdxs{2, 3};
  static constexpr std::array<int, 8> kExtraIdxs{4, 5, 6, 7, 8, 9, 10, 11};
  template <typename T>
  static void Distortion(const T* extra, T u, T v, T* du, T* dv) {
    const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
    const T k3 = extra[4], k4 = extra[5], k5 = extra[6], k6 = extra[7];
    const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    const T r4 = r2 * r2, r6 = r4 * r2;
    const T radial = (T(1) + k1 * r2 + k2 * r4 + k3 * r6) / (T(1) + k4 * r2 + k5 * r4 + k6 * r6);
    *du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2) - u;
    *dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2) - v;
  }
};

// Normalised camera coordinates -> pixels for any model.
template <typename Model, typename T>
void ImgFromCam(const T* params, T u, T v, T* x, T* y) {
  T du, dv;
  Model::Distortion(params + (Model::kExtraIdxs.empty() ? 0 : Model::kExtraIdxs[0]), u, v, &du,
                    &dv);
  const T fx = params[Model::kFocalIdxs[0]];
  const T fy = params[Model::kFocalIdxs[Model::kFocalIdxs.size() - 1]];
  *x = fx * (u + du) + params[Model::kPrincipalPointIdxs[0]];
  *y = fy * (v + dv) + params[Model::kPrincipalPointIdxs[1]];
}

// Calls visitor(ModelType{}) for the model with this id; throws for others.
template <typename Visitor>
decltype(auto) VisitCameraModel(CameraModelId id, Visitor&& visitor) {
  switch (id) {
    case CameraModelId::kSimplePinhole: return visitor(SimplePinholeModel{});
    case CameraModelId::kPinhole: return visitor(PinholeModel{});
    case CameraModelId::kSimpleRadial: return visitor(SimpleRadialModel{});
    case CameraModelId::kRadial: return visitor(RadialModel{});
    case CameraModelId::kOpenCV: return visitor(OpenCVModel{});
    case CameraModelId::kOpenCVFisheye: return visitor(OpenCVFisheyeModel{});
    case CameraModelId::kFullOpenCV: return visitor(FullOpenCVModel{});
    default: break;
  }
  ThrowError("unsupported camera model id {}", static_cast<int>(id));
}

bool IsSupportedCameraModel(int model_id);
std::string CameraModelIdToName(CameraModelId id);
// Returns kInvalid for unknown names.
CameraModelId CameraModelNameToId(std::string_view name);
int CameraModelNumParams(CameraModelId id);

}  // namespace densesfm
