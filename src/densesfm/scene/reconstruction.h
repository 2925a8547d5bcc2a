#pragma once
// The scene model every stage reads and writes: cameras, registered images
// with their 2D observations, and 3D points with tracks. Links between an
// image's Point2D::point3D_id and a point's track are kept consistent by the
// mutators below; Validate() checks them for models read from disk.

#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "densesfm/scene/camera.h"
#include "densesfm/scene/id_map.h"
#include "densesfm/scene/image.h"
#include "densesfm/scene/point3d.h"

namespace densesfm {

class Reconstruction {
 public:
  const IdMap<camera_t, Camera>& Cameras() const { return cameras_; }
  const IdMap<image_t, Image>& Images() const { return images_; }
  const IdMap<point3D_t, Point3D>& Points3D() const { return points3D_; }

  const Camera& GetCamera(camera_t id) const;
  Camera& GetCamera(camera_t id);
  const Image& GetImage(image_t id) const;
  Image& GetImage(image_t id);
  const Point3D& GetPoint3D(point3D_t id) const;
  Point3D& GetPoint3D(point3D_t id);
  const Camera& CameraOf(const Image& image) const { return GetCamera(image.camera_id); }
  const Image* FindImageWithName(const std::string& name) const;

  // Adds or replaces; ids must be valid. AddImage does not link points.
  Camera& AddCamera(Camera camera);
  Image& AddImage(Image image);

  // Creates a point with a fresh id and links every track element to it.
  // Throws if an element refers to an unknown image/observation or to an
  // observation that already has a point.
  point3D_t AddPoint3D(const Eigen::Vector3d& xyz, std::vector<TrackElement> track,
                       const Vector3ub& color = Vector3ub::Zero());
  // Inserts a point exactly as given, without touching image links (for
  // readers, which restore both sides from the file).
  void InsertPoint3DUnlinked(point3D_t id, Point3D point);
  // Removes the point and unlinks its observations.
  void DeletePoint3D(point3D_t id);
  // Adds an observation (image, point2D) to an existing point's track.
  void AddObservation(point3D_t id, const TrackElement& element);
  // Removes one observation; deletes the point if fewer than two remain
  // when delete_short_tracks is true.
  void DeleteObservation(image_t image_id, point2D_t point2D_idx, bool delete_short_tracks = true);
  // Removes an image and every observation in it.
  void DeleteImage(image_t id);

  size_t NumObservations() const;
  double MeanTrackLength() const;
  // Reprojection error of one observation in pixels (inf if behind camera).
  double ReprojectionError(const Point3D& point, const TrackElement& element) const;
  // Recomputes every point's mean reprojection error.
  void UpdatePoint3DErrors();
  // Mean of per-observation reprojection errors over the whole model.
  double ComputeMeanReprojectionError() const;
  // Track length -> number of points.
  std::map<size_t, size_t> TrackLengthHistogram() const;

  // Throws Error describing the first inconsistency: unknown camera ids,
  // invalid camera params, non-finite values, tracks and 2D links that do not
  // resolve or disagree. `source` names the model for the message.
  void Validate(const std::string& source) const;

  // Removes all points and 2D observations (keeps cameras and poses).
  void ClearPoints();

 private:
  IdMap<camera_t, Camera> cameras_;
  IdMap<image_t, Image> images_;
  IdMap<point3D_t, Point3D> points3D_;
  point3D_t next_point3D_id_ = 1;
};

// Adds `point` of `source` to `target` at xyz (e.g. the point moved into
// target's frame): each observation becomes a new keypoint of the image with
// the same id in target, which must exist. Returns the new point's id.
point3D_t AddPointFrom(const Reconstruction& source, const Point3D& point,
                       const Eigen::Vector3d& xyz, Reconstruction* target);

// The fundamental matrix of two posed images, x2^T F x1 = 0, in undistorted
// pixels (K times normalised camera coordinates; exact for any camera model
// once the distortion is removed).
Eigen::Matrix3d FundamentalMatrix(const Camera& camera1, const Image& image1, const Camera& camera2,
                                  const Image& image2);

// Homogeneous undistorted pixel of image position xy: K * normalised
// coordinates, the space in which FundamentalMatrix is exact for any model.
Eigen::Vector3d UndistortedPixel(const Camera& camera, const Eigen::Vector2d& xy);

// Sampson distance (pixels) of the match x1 <-> x2 (homogeneous undistorted
// pixels) from x2^T F x1 = 0; 0 where F constrains nothing (pure rotation).
double SampsonDistance(const Eigen::Matrix3d& F, const Eigen::Vector3d& x1,
                       const Eigen::Vector3d& x2);

// Sampson distance (pixels) between observation xy1 in image 1 and xy2 in
// image 2 under the images' poses, on undistorted pixel coordinates.
double SampsonDistancePx(const Camera& camera1, const Image& image1, const Eigen::Vector2d& xy1,
                         const Camera& camera2, const Image& image2, const Eigen::Vector2d& xy2);

}  // namespace densesfm
