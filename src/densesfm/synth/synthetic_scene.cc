#include "densesfm/synth/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "densesfm/util/error.h"

// World frame: z up, ground plane z = 0, back wall at y = 3; cameras look
// from -y toward the scene centre.

namespace densesfm {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

// splitmix64 finaliser: our own generator so scenes are identical on every
// standard library (std distributions are implementation-defined).
uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

double ToUnit(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(Mix64(seed)) {}
  double Uniform() { return ToUnit(Mix64(state_++)); }
  double Symmetric(double scale) { return scale * (2.0 * Uniform() - 1.0); }
  double Gaussian() {
    const double u1 = 1.0 - Uniform();  // (0, 1], keeps the log finite.
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  Vector3d Gaussian3() {
    const double x = Gaussian(), y = Gaussian(), z = Gaussian();
    return Vector3d(x, y, z);
  }

 private:
  uint64_t state_;
};

// ---- Procedural texture: value noise on an integer lattice. ----

double LatticeValue(int64_t x, int64_t y, int64_t z, uint64_t salt) {
  const uint64_t h = salt + static_cast<uint64_t>(x) * 0x8CB92BA72F3D8DD7ull +
                     static_cast<uint64_t>(y) * 0xD6E8FEB86659FD93ull +
                     static_cast<uint64_t>(z) * 0xA0761D6478BD642Full;
  return ToUnit(Mix64(h));
}

double Fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }

// Smooth noise in [0, 1] with unit feature size.
double ValueNoise(const Vector3d& p, uint64_t salt) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy),
             iz = static_cast<int64_t>(fz);
  const double tx = Fade(p.x() - fx), ty = Fade(p.y() - fy), tz = Fade(p.z() - fz);
  double c[2][2];
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      const double a = LatticeValue(ix, iy + dy, iz + dz, salt);
      const double b = LatticeValue(ix + 1, iy + dy, iz + dz, salt);
      c[dz][dy] = a + tx * (b - a);
    }
  }
  const double e0 = c[0][0] + ty * (c[0][1] - c[0][0]);
  const double e1 = c[1][0] + ty * (c[1][1] - c[1][0]);
  return e0 + tz * (e1 - e0);
}

// Multi-octave noise, roughly zero mean, in about [-1, 1].
double Fbm(const Vector3d& p, uint64_t salt, int octaves) {
  double sum = 0.0, amplitude = 1.0, norm = 0.0, frequency = 1.0;
  for (int o = 0; o < octaves; ++o) {
    // Non-integer lacunarity and per-octave shifts avoid lattice alignment.
    sum += amplitude * (ValueNoise(p * frequency + Vector3d(o * 7.31, o * 3.17, o * 5.53),
                                   salt + static_cast<uint64_t>(o)) -
                        0.5);
    norm += amplitude;
    amplitude *= 0.55;
    frequency *= 2.07;
  }
  return 2.0 * sum / norm;
}

struct Texture {
  double noise_frequency = 4.0;  // Features per metre of the base octave.
  double checker_cell = 0.0;     // Metres; 0 = no checker.
  double blob_frequency = 0.0;   // 0 = no blobs.
  uint64_t salt = 0;
  Vector3d offset = Vector3d::Zero();  // Keeps lattice/checker edges off faces.
};

// ---- Geometry. ----

enum class PrimitiveType { kQuad, kBox, kSphere };

struct Primitive {
  PrimitiveType type = PrimitiveType::kBox;
  Vector3d center = Vector3d::Zero();
  Matrix3d world_from_local = Matrix3d::Identity();  // Quad: local +z is the normal.
  Vector3d half = Vector3d::Ones();               // Quad: half sizes in x, y; sphere: radius in x.
  Vector3d base_color = Vector3d::Constant(0.6);  // Linear RGB albedo.
  Texture texture;

  double Area() const {
    switch (type) {
      case PrimitiveType::kQuad: return 4.0 * half.x() * half.y();
      case PrimitiveType::kBox:
        return 8.0 * (half.x() * half.y() + half.y() * half.z() + half.x() * half.z());
      case PrimitiveType::kSphere: return 4.0 * std::numbers::pi * half.x() * half.x();
    }
    return 0.0;
  }
};

struct Hit {
  double t = std::numeric_limits<double>::infinity();
  int primitive = -1;
  Vector3d normal = Vector3d::Zero();
};

// Rays start at camera centres, so hits closer than this are never real.
constexpr double kMinT = 1e-9;

// Updates `hit` if the primitive is hit at kMinT < t < hit->t. Directions need
// not be normalised: t is in units of |direction|.
void IntersectPrimitive(const Primitive& prim, int index, const Vector3d& origin,
                        const Vector3d& direction, Hit* hit) {
  if (prim.type == PrimitiveType::kSphere) {
    const Vector3d oc = origin - prim.center;
    const double a = direction.squaredNorm();
    const double b = oc.dot(direction);
    const double c = oc.squaredNorm() - prim.half.x() * prim.half.x();
    const double disc = b * b - a * c;
    if (disc < 0.0) return;
    const double t = (-b - std::sqrt(disc)) / a;  // Near root; origins are outside.
    if (t <= kMinT || t >= hit->t) return;
    hit->t = t;
    hit->primitive = index;
    hit->normal = (origin + t * direction - prim.center).normalized();
    return;
  }
  const Matrix3d& r = prim.world_from_local;
  const Vector3d o = r.transpose() * (origin - prim.center);
  const Vector3d d = r.transpose() * direction;
  if (prim.type == PrimitiveType::kQuad) {
    if (d.z() == 0.0) return;
    const double t = -o.z() / d.z();
    if (t <= kMinT || t >= hit->t) return;
    const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
    if (std::abs(x) > prim.half.x() || std::abs(y) > prim.half.y()) return;
    hit->t = t;
    hit->primitive = index;
    hit->normal = r.col(2);
    return;
  }
  // Box: slab test in the local frame.
  double t_near = -std::numeric_limits<double>::infinity();
  double t_far = std::numeric_limits<double>::infinity();
  int near_axis = -1;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0.0) {
      if (std::abs(o[i]) > prim.half[i]) return;
      continue;
    }
    double t1 = (-prim.half[i] - o[i]) / d[i];
    double t2 = (prim.half[i] - o[i]) / d[i];
    if (t1 > t2) std::swap(t1, t2);
    if (t1 > t_near) {
      t_near = t1;
      near_axis = i;
    }
    t_far = std::min(t_far, t2);
    if (t_near > t_far) return;
  }
  if (near_axis < 0 || t_near <= kMinT || t_near >= hit->t) return;
  hit->t = t_near;
  hit->primitive = index;
  hit->normal = (d[near_axis] > 0.0 ? -1.0 : 1.0) * r.col(near_axis);
}

// Strictly inside the solid (quads bound the half-space behind them).
bool InsidePrimitive(const Primitive& prim, const Vector3d& point, double margin) {
  if (prim.type == PrimitiveType::kSphere) {
    return (point - prim.center).norm() < prim.half.x() - margin;
  }
  const Vector3d q = prim.world_from_local.transpose() * (point - prim.center);
  if (prim.type == PrimitiveType::kQuad) {
    return std::abs(q.x()) <= prim.half.x() && std::abs(q.y()) <= prim.half.y() && q.z() < -margin;
  }
  return (q.cwiseAbs() - prim.half).maxCoeff() < -margin;
}

// Uniform (area) sample on the primitive's surface with its outward normal.
void SamplePrimitive(const Primitive& prim, Rng& rng, Vector3d* point, Vector3d* normal) {
  const Matrix3d& r = prim.world_from_local;
  if (prim.type == PrimitiveType::kSphere) {
    Vector3d n = rng.Gaussian3();
    while (n.norm() < 1e-12) n = rng.Gaussian3();
    n.normalize();
    *normal = n;
    *point = prim.center + prim.half.x() * n;
    return;
  }
  if (prim.type == PrimitiveType::kQuad) {
    const Vector3d q(rng.Symmetric(prim.half.x()), rng.Symmetric(prim.half.y()), 0.0);
    *point = prim.center + r * q;
    *normal = r.col(2);
    return;
  }
  const Vector3d& h = prim.half;
  const double areas[3] = {h.y() * h.z(), h.x() * h.z(), h.x() * h.y()};
  double pick = rng.Uniform() * (areas[0] + areas[1] + areas[2]);
  int axis = 0;
  while (axis < 2 && pick >= areas[axis]) pick -= areas[axis++];
  const double sign = rng.Uniform() < 0.5 ? -1.0 : 1.0;
  Vector3d q(rng.Symmetric(h.x()), rng.Symmetric(h.y()), rng.Symmetric(h.z()));
  q[axis] = sign * h[axis];
  *point = prim.center + r * q;
  *normal = sign * r.col(axis);
}

Matrix3d RotationFromAngles(double yaw_deg, double pitch_deg, double roll_deg) {
  constexpr double kDeg = std::numbers::pi / 180.0;
  return (Eigen::AngleAxisd(yaw_deg * kDeg, Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch_deg * kDeg, Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll_deg * kDeg, Vector3d::UnitX()))
      .toRotationMatrix();
}

// A camera's ray generator, derived from the model so CastRay and the
// renderer use identical arithmetic.
struct RayFrame {
  Matrix3d world_from_cam;
  Vector3d center;
  double fx, fy, cx, cy;

  RayFrame(const Image& image, const Camera& camera)
      : world_from_cam(image.cam_from_world.rotation.toRotationMatrix().transpose()),
        center(image.ProjectionCenter()), fx(camera.FocalLengthX()), fy(camera.FocalLengthY()),
        cx(camera.PrincipalPointX()), cy(camera.PrincipalPointY()) {}

  // Camera-space z of the ray at parameter t is exactly t (direction z = 1).
  Vector3d Direction(double x, double y) const {
    return world_from_cam * Vector3d((x - cx) / fx, (y - cy) / fy, 1.0);
  }
};

uint8_t ToByte(double value) {
  return static_cast<uint8_t>(std::lround(std::clamp(value, 0.0, 1.0) * 255.0));
}

struct SceneGeometry {
  std::vector<Primitive> primitives;
  Vector3d light_position = Vector3d(3.0, -4.0, 7.0);
  Vector3d sky_color = Vector3d(0.78, 0.86, 0.95);
  double texture_contrast = 1.0;
  Vector3d scene_center = Vector3d::Zero();

  Hit Intersect(const Vector3d& origin, const Vector3d& direction,
                double t_max = std::numeric_limits<double>::infinity()) const {
    Hit hit;
    hit.t = t_max;
    for (int i = 0; i < static_cast<int>(primitives.size()); ++i) {
      IntersectPrimitive(primitives[i], i, origin, direction, &hit);
    }
    if (hit.primitive < 0) hit.t = std::numeric_limits<double>::infinity();
    return hit;
  }

  Vector3d Albedo(const Primitive& prim, const Vector3d& point) const {
    if (texture_contrast == 0.0) return prim.base_color;
    const Texture& tex = prim.texture;
    // Texture space moves with the object and is offset so that lattice and
    // checker boundaries do not coincide with planar faces.
    const Vector3d q = prim.world_from_local.transpose() * (point - prim.center) + tex.offset;
    double value = 0.9 * Fbm(q * tex.noise_frequency, tex.salt, 4);
    if (tex.checker_cell > 0.0) {
      const Vector3d c = q / tex.checker_cell;
      const auto parity =
          static_cast<int64_t>(std::floor(c.x()) + std::floor(c.y()) + std::floor(c.z()));
      value += (parity & 1) ? 0.3 : -0.3;
    }
    if (tex.blob_frequency > 0.0) {
      const double blob = ValueNoise(q * tex.blob_frequency, tex.salt + 101);
      value += blob > 0.62 ? 0.4 : -0.06;
    }
    // Low-frequency hue variation so the colour channels are not redundant.
    const double hue = Fbm(q * (0.5 * tex.noise_frequency), tex.salt + 202, 2);
    const Vector3d modulation(value + 0.35 * hue, value - 0.15 * hue, value - 0.25 * hue);
    return (prim.base_color.array() * (1.0 + texture_contrast * modulation.array()).max(0.05))
        .min(1.0)
        .matrix();
  }

  // Lambertian radiance from the point light plus ambient: smooth shading
  // even without texture, and the same value from every viewpoint.
  Vector3d Radiance(int primitive, const Vector3d& point, const Vector3d& normal) const {
    const Vector3d to_light = (light_position - point).normalized();
    const double shade = 0.35 + 0.75 * std::max(0.0, normal.dot(to_light));
    return shade * Albedo(primitives[primitive], point);
  }

  Vector3d Trace(const Vector3d& origin, const Vector3d& direction) const {
    const Hit hit = Intersect(origin, direction);
    if (hit.primitive < 0) return sky_color;
    return Radiance(hit.primitive, origin + hit.t * direction, hit.normal);
  }
};

}  // namespace

// The header only forward-declares this; the implementation stays local.
struct SyntheticScene::Geometry : SceneGeometry {};

void SyntheticSceneOptions::Check() const {
  DENSESFM_CHECK_OPTION("synth", num_images >= 1 && num_images <= 100000);
  DENSESFM_CHECK_OPTION("synth", width >= 8 && width <= 16384);
  DENSESFM_CHECK_OPTION("synth", height >= 8 && height <= 16384);
  DENSESFM_CHECK_OPTION("synth", std::isfinite(focal_length) && focal_length > 0.0);
  // Cameras must stay outside the objects (which extend ~2 m from the centre).
  DENSESFM_CHECK_OPTION("synth", orbit_radius >= 2.5 && orbit_radius <= 100.0);
  DENSESFM_CHECK_OPTION("synth", orbit_arc_degrees >= 0.0 && orbit_arc_degrees <= 180.0);
  // The forward path stops before the occluder (at 45% of the radius).
  DENSESFM_CHECK_OPTION("synth", forward_distance >= 0.0 && forward_distance <= 0.4 * orbit_radius);
  DENSESFM_CHECK_OPTION("synth", texture_contrast >= 0.0 && texture_contrast <= 1.0);
  DENSESFM_CHECK_OPTION("synth", supersampling >= 1 && supersampling <= 8);
  DENSESFM_CHECK_OPTION("synth", noise_sigma >= 0.0 && noise_sigma <= 255.0);
  DENSESFM_CHECK_OPTION("synth", num_gt_points >= 0 && num_gt_points <= 100000000);
}

std::optional<Eigen::Vector3d> SyntheticScene::CastRay(image_t image_id,
                                                       const Eigen::Vector2d& xy) const {
  const Image& image = model_.GetImage(image_id);
  const RayFrame frame(image, model_.CameraOf(image));
  const Vector3d direction = frame.Direction(xy.x(), xy.y());
  const Hit hit = geometry_->Intersect(frame.center, direction);
  if (hit.primitive < 0) return std::nullopt;
  return Vector3d(frame.center + hit.t * direction);
}

bool SyntheticScene::IsVisible(image_t image_id, const Eigen::Vector3d& point) const {
  return IsVisible(image_id, point, kDefaultVisibilityTolerance);
}

bool SyntheticScene::IsVisible(image_t image_id, const Eigen::Vector3d& point,
                               double relative_tolerance) const {
  const Image& image = model_.GetImage(image_id);
  const Camera& camera = model_.CameraOf(image);
  Vector2d xy;
  if (!camera.ProjectPoint(image.cam_from_world * point, &xy)) return false;
  if (!(xy.x() >= 0.0 && xy.y() >= 0.0 && xy.x() < static_cast<double>(camera.width) &&
        xy.y() < static_cast<double>(camera.height))) {
    return false;
  }
  // The point is at t = 1 along this ray; anything clearly nearer hides it.
  const Vector3d center = image.ProjectionCenter();
  const Hit hit = geometry_->Intersect(center, point - center, 1.0 - relative_tolerance);
  return hit.primitive < 0;
}

std::optional<Eigen::Vector2d> SyntheticScene::Correspondence(image_t image_a, image_t image_b,
                                                              const Eigen::Vector2d& xy_a) const {
  const std::optional<Vector3d> point = CastRay(image_a, xy_a);
  if (!point || !IsVisible(image_b, *point)) return std::nullopt;
  const Image& image = model_.GetImage(image_b);
  Vector2d xy_b;
  if (!model_.CameraOf(image).ProjectPoint(image.cam_from_world * *point, &xy_b)) {
    return std::nullopt;
  }
  return xy_b;
}

namespace {

Primitive MakeQuad(const Vector3d& center, const Matrix3d& world_from_local, double half_x,
                   double half_y, const Vector3d& color) {
  Primitive p;
  p.type = PrimitiveType::kQuad;
  p.center = center;
  p.world_from_local = world_from_local;
  p.half = Vector3d(half_x, half_y, 0.0);
  p.base_color = color;
  return p;
}

Primitive MakeBox(const Vector3d& center, const Matrix3d& world_from_local, const Vector3d& half,
                  const Vector3d& color) {
  Primitive p;
  p.type = PrimitiveType::kBox;
  p.center = center;
  p.world_from_local = world_from_local;
  p.half = half;
  p.base_color = color;
  return p;
}

void BuildGeometry(const SyntheticSceneOptions& options, SceneGeometry* geometry) {
  geometry->texture_contrast = options.texture_contrast;
  geometry->scene_center = Vector3d(0.0, 0.4, 0.55);
  Rng rng(options.seed ^ 0x6E6F6D6574727931ull);
  const auto jitter3 = [&](double scale) {
    const double x = rng.Symmetric(scale), y = rng.Symmetric(scale), z = rng.Symmetric(scale);
    return Vector3d(x, y, z);
  };
  auto& prims = geometry->primitives;

  // Ground (z = 0, normal +z) and back wall (y = 3, normal -y).
  prims.push_back(MakeQuad(Vector3d(0.0, -2.5, 0.0), Matrix3d::Identity(), 7.0, 5.5,
                           Vector3d(0.55, 0.50, 0.42)));
  prims.back().texture.checker_cell = 0.5;
  prims.back().texture.noise_frequency = 3.0;
  Matrix3d wall_frame;
  wall_frame.col(0) = Vector3d::UnitX();
  wall_frame.col(1) = Vector3d::UnitZ();
  wall_frame.col(2) = -Vector3d::UnitY();
  prims.push_back(
      MakeQuad(Vector3d(0.0, 3.0, 2.25), wall_frame, 7.0, 2.25, Vector3d(0.62, 0.62, 0.68)));
  prims.back().texture.blob_frequency = 2.0;
  prims.back().texture.noise_frequency = 3.5;

  // Three boxes in varied orientations; seed jitters placement and angles.
  prims.push_back(MakeBox(Vector3d(-1.0, 0.2, 0.4) + jitter3(0.05).cwiseProduct(Vector3d(1, 1, 0)),
                          RotationFromAngles(25.0 + rng.Symmetric(10.0), 0.0, 0.0),
                          Vector3d(0.4, 0.4, 0.4), Vector3d(0.78, 0.32, 0.26)));
  prims.back().texture.noise_frequency = 6.0;
  prims.back().texture.checker_cell = 0.2;
  prims.push_back(
      MakeBox(Vector3d(0.95, 0.7, 0.5) + jitter3(0.05),
              RotationFromAngles(-40.0 + rng.Symmetric(10.0), 12.0 + rng.Symmetric(5.0), 8.0),
              Vector3d(0.3, 0.45, 0.55), Vector3d(0.30, 0.66, 0.36)));
  prims.back().texture.noise_frequency = 5.0;
  prims.back().texture.blob_frequency = 4.0;
  prims.push_back(MakeBox(Vector3d(0.15, -0.55, 0.3) + jitter3(0.05),
                          RotationFromAngles(35.0 + rng.Symmetric(15.0), 30.0 + rng.Symmetric(10.0),
                                             20.0 + rng.Symmetric(10.0)),
                          Vector3d(0.22, 0.22, 0.22), Vector3d(0.30, 0.42, 0.78)));
  prims.back().texture.noise_frequency = 8.0;
  // Sphere resting on the ground.
  {
    Primitive sphere;
    sphere.type = PrimitiveType::kSphere;
    const double radius = 0.6;
    sphere.center = Vector3d(-0.35 + rng.Symmetric(0.05), 1.5 + rng.Symmetric(0.05), radius);
    sphere.half = Vector3d(radius, 0.0, 0.0);
    sphere.base_color = Vector3d(0.82, 0.72, 0.30);
    sphere.texture.noise_frequency = 5.0;
    sphere.texture.blob_frequency = 3.0;
    prims.push_back(sphere);
  }
  // Thin pole between the cameras and the scene: occludes different parts of
  // the scene in different views.
  if (options.add_occluder) {
    prims.push_back(MakeBox(Vector3d(0.3, -0.45 * options.orbit_radius, 0.9),
                            RotationFromAngles(20.0, 0.0, 0.0), Vector3d(0.04, 0.04, 0.9),
                            Vector3d(0.55, 0.45, 0.60)));
    prims.back().texture.noise_frequency = 10.0;
  }
  for (size_t i = 0; i < prims.size(); ++i) {
    Texture& tex = prims[i].texture;
    tex.salt = Mix64(options.seed * 0x100000001B3ull + i);
    tex.offset = Vector3d(10.0, 20.0, 30.0) + jitter3(5.0);
  }
}

void Render(const SceneGeometry& geometry, const RayFrame& frame,
            const SyntheticSceneOptions& options, uint64_t noise_key, SyntheticView* view) {
  const int ss = options.supersampling;
  const double inv_ss = 1.0 / ss;
  const double inv_samples = 1.0 / (ss * ss);
  const bool centre_is_sample = ss % 2 == 1;
  view->image.create(options.height, options.width, CV_8UC3);
  view->depth.create(options.height, options.width, CV_32F);
#pragma omp parallel for schedule(dynamic, 4)
  for (int i = 0; i < options.height; ++i) {
    auto* color_row = view->image.ptr<cv::Vec3b>(i);
    auto* depth_row = view->depth.ptr<float>(i);
    for (int j = 0; j < options.width; ++j) {
      Vector3d sum = Vector3d::Zero();
      double depth = 0.0;
      for (int sy = 0; sy < ss; ++sy) {
        for (int sx = 0; sx < ss; ++sx) {
          const Vector3d direction =
              frame.Direction(j + (sx + 0.5) * inv_ss, i + (sy + 0.5) * inv_ss);
          const Hit hit = geometry.Intersect(frame.center, direction);
          if (hit.primitive < 0) {
            sum += geometry.sky_color;
            continue;
          }
          sum += geometry.Radiance(hit.primitive, frame.center + hit.t * direction, hit.normal);
          if (centre_is_sample && 2 * sx + 1 == ss && 2 * sy + 1 == ss) depth = hit.t;
        }
      }
      if (!centre_is_sample) {
        const Hit hit = geometry.Intersect(frame.center, frame.Direction(j + 0.5, i + 0.5));
        if (hit.primitive >= 0) depth = hit.t;
      }
      depth_row[j] = static_cast<float>(depth);
      Vector3d rgb = sum * inv_samples;
      if (options.noise_sigma > 0.0) {
        // Counter-based noise: independent of thread scheduling.
        Rng rng(noise_key + static_cast<uint64_t>(i) * static_cast<uint64_t>(options.width) +
                static_cast<uint64_t>(j));
        rgb += (options.noise_sigma / 255.0) * rng.Gaussian3();
      }
      color_row[j] = cv::Vec3b(ToByte(rgb.z()), ToByte(rgb.y()), ToByte(rgb.x()));
    }
  }
}

PointCloud SampleGtPoints(const SceneGeometry& geometry, int num_points, uint64_t seed) {
  PointCloud cloud;
  if (num_points == 0) return cloud;
  const auto& prims = geometry.primitives;
  std::vector<double> cumulative;
  double total = 0.0;
  for (const Primitive& p : prims) cumulative.push_back(total += p.Area());
  Rng rng(seed ^ 0x7074732D67742D31ull);
  cloud.points.reserve(num_points);
  cloud.colors.reserve(num_points);
  cloud.normals.reserve(num_points);
  // Negative margin: points on another solid's surface (box bottoms on the
  // ground and the ground beneath them) are hidden too and left out.
  constexpr double kInsideMargin = -1e-6;
  const int64_t max_attempts = 100 * static_cast<int64_t>(num_points);
  for (int64_t attempt = 0;
       attempt < max_attempts && static_cast<int>(cloud.points.size()) < num_points; ++attempt) {
    const double pick = rng.Uniform() * total;
    const int index = static_cast<int>(std::min<ptrdiff_t>(
        std::upper_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin(),
        static_cast<ptrdiff_t>(prims.size()) - 1));
    Vector3d point, normal;
    SamplePrimitive(prims[index], rng, &point, &normal);
    // Parts buried in another solid are not surface of the scene.
    bool buried = false;
    for (int k = 0; k < static_cast<int>(prims.size()) && !buried; ++k) {
      buried = k != index && InsidePrimitive(prims[k], point, kInsideMargin);
    }
    if (buried) continue;
    const Vector3d rgb = geometry.Radiance(index, point, normal);
    cloud.points.push_back(point);
    cloud.normals.push_back(normal);
    cloud.colors.push_back(Vector3ub(ToByte(rgb.x()), ToByte(rgb.y()), ToByte(rgb.z())));
  }
  return cloud;
}

}  // namespace

SyntheticScene GenerateSyntheticScene(const SyntheticSceneOptions& options) {
  options.Check();
  SyntheticScene scene;
  auto geometry = std::make_shared<SyntheticScene::Geometry>();
  BuildGeometry(options, geometry.get());
  scene.geometry_ = geometry;

  constexpr camera_t kCameraId = 1;
  scene.model_.AddCamera(Camera::Create(kCameraId, CameraModelId::kPinhole, options.focal_length,
                                        static_cast<uint64_t>(options.width),
                                        static_cast<uint64_t>(options.height)));
  constexpr double kDeg = std::numbers::pi / 180.0;
  const double r = options.orbit_radius;
  const Vector3d target = geometry->scene_center;
  Rng rng(options.seed ^ 0x63616D6572617331ull);
  const int n = options.num_images;
  for (int k = 0; k < n; ++k) {
    const double s = n == 1 ? 0.5 : static_cast<double>(k) / (n - 1);
    // Slight, varying elevation so the camera centres are not coplanar.
    const double elevation = (20.0 + 3.0 * std::cos(std::numbers::pi * s)) * kDeg;
    Vector3d center;
    if (options.camera_path == SyntheticSceneOptions::CameraPath::kOrbit) {
      const double azimuth = options.orbit_arc_degrees * (s - 0.5) * kDeg;
      center = target + r * Vector3d(std::cos(elevation) * std::sin(azimuth),
                                     -std::cos(elevation) * std::cos(azimuth), std::sin(elevation));
    } else {
      const double elevation0 = 20.0 * kDeg;
      const Vector3d start =
          target + r * Vector3d(0.0, -std::cos(elevation0), std::sin(elevation0));
      center = start + s * options.forward_distance * (target - start).normalized();
    }
    center += 0.004 * r * rng.Gaussian3();
    const Vector3d look_at = target + 0.02 * rng.Gaussian3();

    Image image;
    image.image_id = static_cast<image_t>(k + 1);
    image.name = fmt::format("view_{:03d}.png", k);
    image.camera_id = kCameraId;
    image.cam_from_world = LookAt(center, look_at);
    scene.model_.AddImage(image);
  }

  const Camera& camera = scene.model_.GetCamera(kCameraId);
  for (const auto& [image_id, image] : scene.model_.Images()) {
    SyntheticView view;
    view.image_id = image_id;
    Render(*geometry, RayFrame(image, camera), options,
           Mix64(options.seed ^ (0x6E6F697365ull + image_id)) << 20, &view);
    scene.views_.push_back(std::move(view));
  }
  scene.gt_points_ = SampleGtPoints(*geometry, options.num_gt_points, options.seed);
  return scene;
}

}  // namespace densesfm
