#include "densesfm/scene/reconstruction.h"

#include <cmath>
#include <limits>
#include <unordered_set>

#include "densesfm/util/error.h"

namespace densesfm {

const Camera& Reconstruction::GetCamera(camera_t id) const {
  if (const Camera* c = cameras_.find(id)) return *c;
  ThrowError("camera {} is not in the model", id);
}
Camera& Reconstruction::GetCamera(camera_t id) {
  if (Camera* c = cameras_.find(id)) return *c;
  ThrowError("camera {} is not in the model", id);
}
const Image& Reconstruction::GetImage(image_t id) const {
  if (const Image* i = images_.find(id)) return *i;
  ThrowError("image {} is not in the model", id);
}
Image& Reconstruction::GetImage(image_t id) {
  if (Image* i = images_.find(id)) return *i;
  ThrowError("image {} is not in the model", id);
}
const Point3D& Reconstruction::GetPoint3D(point3D_t id) const {
  if (const Point3D* p = points3D_.find(id)) return *p;
  ThrowError("point3D {} is not in the model", id);
}
Point3D& Reconstruction::GetPoint3D(point3D_t id) {
  if (Point3D* p = points3D_.find(id)) return *p;
  ThrowError("point3D {} is not in the model", id);
}

const Image* Reconstruction::FindImageWithName(const std::string& name) const {
  for (const auto& [id, image] : images_) {
    if (image.name == name) return &image;
  }
  return nullptr;
}

Camera& Reconstruction::AddCamera(Camera camera) {
  if (camera.camera_id == kInvalidCameraId) ThrowError("camera id is invalid");
  const camera_t id = camera.camera_id;
  return cameras_.insert(id, std::move(camera));
}

Image& Reconstruction::AddImage(Image image) {
  if (image.image_id == kInvalidImageId) ThrowError("image id is invalid");
  const image_t id = image.image_id;
  return images_.insert(id, std::move(image));
}

point3D_t Reconstruction::AddPoint3D(const Eigen::Vector3d& xyz, std::vector<TrackElement> track,
                                     const Vector3ub& color) {
  for (const TrackElement& el : track) {
    const Image& image = GetImage(el.image_id);
    if (el.point2D_idx >= image.points2D.size()) {
      ThrowError("image {} has no observation {}", el.image_id, el.point2D_idx);
    }
    if (image.points2D[el.point2D_idx].HasPoint3D()) {
      ThrowError("observation {} of image {} already belongs to point {}", el.point2D_idx,
                 el.image_id, image.points2D[el.point2D_idx].point3D_id);
    }
  }
  const point3D_t id = next_point3D_id_++;
  for (const TrackElement& el : track) {
    images_.at(el.image_id).points2D[el.point2D_idx].point3D_id = id;
  }
  Point3D point;
  point.xyz = xyz;
  point.color = color;
  point.track = std::move(track);
  points3D_.insert(id, std::move(point));
  return id;
}

void Reconstruction::InsertPoint3DUnlinked(point3D_t id, Point3D point) {
  if (id == kInvalidPoint3DId) ThrowError("point3D id is invalid");
  points3D_.insert(id, std::move(point));
  next_point3D_id_ = std::max(next_point3D_id_, id + 1);
}

void Reconstruction::DeletePoint3D(point3D_t id) {
  Point3D* point = points3D_.find(id);
  if (point == nullptr) return;
  for (const TrackElement& el : point->track) {
    if (Image* image = images_.find(el.image_id);
        image != nullptr && el.point2D_idx < image->points2D.size() &&
        image->points2D[el.point2D_idx].point3D_id == id) {
      image->points2D[el.point2D_idx].point3D_id = kInvalidPoint3DId;
    }
  }
  points3D_.erase(id);
}

void Reconstruction::AddObservation(point3D_t id, const TrackElement& element) {
  Point3D& point = GetPoint3D(id);
  Image& image = GetImage(element.image_id);
  if (element.point2D_idx >= image.points2D.size()) {
    ThrowError("image {} has no observation {}", element.image_id, element.point2D_idx);
  }
  Point2D& p2 = image.points2D[element.point2D_idx];
  if (p2.HasPoint3D()) {
    ThrowError("observation {} of image {} already belongs to point {}", element.point2D_idx,
               element.image_id, p2.point3D_id);
  }
  p2.point3D_id = id;
  point.track.push_back(element);
}

void Reconstruction::DeleteObservation(image_t image_id, point2D_t point2D_idx,
                                       bool delete_short_tracks) {
  Image& image = GetImage(image_id);
  if (point2D_idx >= image.points2D.size()) return;
  const point3D_t id = image.points2D[point2D_idx].point3D_id;
  if (id == kInvalidPoint3DId) return;
  image.points2D[point2D_idx].point3D_id = kInvalidPoint3DId;
  Point3D* point = points3D_.find(id);
  if (point == nullptr) return;
  std::erase(point->track, TrackElement{image_id, point2D_idx});
  if (delete_short_tracks && point->track.size() < 2) DeletePoint3D(id);
}

void Reconstruction::DeleteImage(image_t id) {
  Image* image = images_.find(id);
  if (image == nullptr) return;
  for (point2D_t idx = 0; idx < image->points2D.size(); ++idx) {
    if (image->points2D[idx].HasPoint3D()) DeleteObservation(id, idx);
  }
  images_.erase(id);
}

size_t Reconstruction::NumObservations() const {
  size_t count = 0;
  for (const auto& [id, point] : points3D_) count += point.track.size();
  return count;
}

double Reconstruction::MeanTrackLength() const {
  if (points3D_.empty()) return 0.0;
  return static_cast<double>(NumObservations()) / static_cast<double>(points3D_.size());
}

double Reconstruction::ReprojectionError(const Point3D& point, const TrackElement& el) const {
  const Image& image = GetImage(el.image_id);
  Eigen::Vector2d projected;
  if (!CameraOf(image).ProjectPoint(image.cam_from_world * point.xyz, &projected)) {
    return std::numeric_limits<double>::infinity();
  }
  return (projected - image.points2D.at(el.point2D_idx).xy).norm();
}

void Reconstruction::UpdatePoint3DErrors() {
  for (auto& [id, point] : points3D_) {
    if (point.track.empty()) {
      point.error = -1.0;
      continue;
    }
    double sum = 0.0;
    for (const TrackElement& el : point.track) sum += ReprojectionError(point, el);
    point.error = sum / static_cast<double>(point.track.size());
  }
}

double Reconstruction::ComputeMeanReprojectionError() const {
  double sum = 0.0;
  size_t count = 0;
  for (const auto& [id, point] : points3D_) {
    for (const TrackElement& el : point.track) {
      sum += ReprojectionError(point, el);
      ++count;
    }
  }
  return count == 0 ? 0.0 : sum / static_cast<double>(count);
}

std::map<size_t, size_t> Reconstruction::TrackLengthHistogram() const {
  std::map<size_t, size_t> histogram;
  for (const auto& [id, point] : points3D_) ++histogram[point.track.size()];
  return histogram;
}

void Reconstruction::Validate(const std::string& source) const {
  for (const auto& [id, camera] : cameras_) {
    if (!camera.VerifyParams()) {
      ThrowError("{}: camera {} ({}) has {} parameters or non-finite values, expected {} ({})",
                 source, id, camera.ModelName(), camera.params.size(),
                 CameraModelNumParams(camera.model_id), camera.ParamsInfo());
    }
    if (camera.width == 0 || camera.height == 0) {
      ThrowError("{}: camera {} has an empty image size {}x{}", source, id, camera.width,
                 camera.height);
    }
  }
  std::unordered_set<std::string> names;
  for (const auto& [id, image] : images_) {
    if (!cameras_.contains(image.camera_id)) {
      ThrowError("{}: image {} ('{}') refers to camera {}, which is not in the model", source, id,
                 image.name, image.camera_id);
    }
    if (!names.insert(image.name).second) {
      ThrowError("{}: image name '{}' appears twice", source, image.name);
    }
    if (!image.cam_from_world.rotation.coeffs().allFinite() ||
        !image.cam_from_world.translation.allFinite() ||
        image.cam_from_world.rotation.norm() < 1e-9) {
      ThrowError("{}: image {} ('{}') has a non-finite or zero pose", source, id, image.name);
    }
    for (size_t idx = 0; idx < image.points2D.size(); ++idx) {
      const Point2D& p2 = image.points2D[idx];
      if (!p2.xy.allFinite()) {
        ThrowError("{}: image {} observation {} has non-finite coordinates", source, id, idx);
      }
      if (!p2.HasPoint3D()) continue;
      const Point3D* point = points3D_.find(p2.point3D_id);
      if (point == nullptr) {
        ThrowError("{}: image {} observation {} refers to point {}, which is not in the model",
                   source, id, idx, p2.point3D_id);
      }
      const TrackElement el{id, static_cast<point2D_t>(idx)};
      if (std::find(point->track.begin(), point->track.end(), el) == point->track.end()) {
        ThrowError("{}: image {} observation {} links to point {}, whose track lacks it", source,
                   id, idx, p2.point3D_id);
      }
    }
  }
  for (const auto& [id, point] : points3D_) {
    if (!point.xyz.allFinite() || !std::isfinite(point.error)) {
      ThrowError("{}: point {} has non-finite coordinates or error", source, id);
    }
    for (const TrackElement& el : point.track) {
      const Image* image = images_.find(el.image_id);
      if (image == nullptr) {
        ThrowError("{}: point {} has an observation in image {}, which is not in the model", source,
                   id, el.image_id);
      }
      if (el.point2D_idx >= image->points2D.size() ||
          image->points2D[el.point2D_idx].point3D_id != id) {
        ThrowError("{}: point {} refers to observation {} of image {}, which does not link back",
                   source, id, el.point2D_idx, el.image_id);
      }
    }
  }
}

void Reconstruction::ClearPoints() {
  points3D_.clear();
  for (auto& [id, image] : images_) image.points2D.clear();
}

point3D_t AddPointFrom(const Reconstruction& source, const Point3D& point,
                       const Eigen::Vector3d& xyz, Reconstruction* target) {
  std::vector<TrackElement> track;
  for (const TrackElement& element : point.track) {
    Image& image = target->GetImage(element.image_id);
    Point2D observation;
    observation.xy = source.GetImage(element.image_id).points2D[element.point2D_idx].xy;
    image.points2D.push_back(observation);
    track.push_back({element.image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
  }
  return target->AddPoint3D(xyz, std::move(track), point.color);
}

Eigen::Matrix3d FundamentalMatrix(const Camera& camera1, const Image& image1, const Camera& camera2,
                                  const Image& image2) {
  const Rigid3d cam2_from_cam1 = image2.cam_from_world * image1.cam_from_world.Inverse();
  const Eigen::Vector3d t = cam2_from_cam1.translation;
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d E = tx * cam2_from_cam1.rotation.toRotationMatrix();
  return camera2.CalibrationMatrix().inverse().transpose() * E *
         camera1.CalibrationMatrix().inverse();
}

double SampsonDistance(const Eigen::Matrix3d& F, const Eigen::Vector3d& x1,
                       const Eigen::Vector3d& x2) {
  const Eigen::Vector3d Fx1 = F * x1, Ftx2 = F.transpose() * x2;
  const double den =
      Fx1.x() * Fx1.x() + Fx1.y() * Fx1.y() + Ftx2.x() * Ftx2.x() + Ftx2.y() * Ftx2.y();
  if (!(den > 0)) return 0.0;
  return std::abs(x2.dot(Fx1)) / std::sqrt(den);
}

Eigen::Vector3d UndistortedPixel(const Camera& camera, const Eigen::Vector2d& xy) {
  return camera.CalibrationMatrix() * camera.CamFromImg(xy).homogeneous();
}

double SampsonDistancePx(const Camera& camera1, const Image& image1, const Eigen::Vector2d& xy1,
                         const Camera& camera2, const Image& image2, const Eigen::Vector2d& xy2) {
  return SampsonDistance(FundamentalMatrix(camera1, image1, camera2, image2),
                         UndistortedPixel(camera1, xy1), UndistortedPixel(camera2, xy2));
}

}  // namespace densesfm
