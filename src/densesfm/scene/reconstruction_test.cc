#include "densesfm/scene/reconstruction.h"

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

Reconstruction TwoViewModel() {
  Reconstruction rec;
  rec.AddCamera(Camera::Create(1, CameraModelId::kSimplePinhole, 100, 64, 48));
  for (image_t id = 1; id <= 2; ++id) {
    Image image;
    image.image_id = id;
    image.name = "img" + std::to_string(id) + ".png";
    image.camera_id = 1;
    image.cam_from_world.translation = Eigen::Vector3d(id == 1 ? 0.0 : -1.0, 0, 0);
    rec.AddImage(image);
  }
  // Observe X = (0.5, 0, 5) exactly in both images.
  const Eigen::Vector3d x(0.5, 0, 5);
  for (image_t id = 1; id <= 2; ++id) {
    Image& image = rec.GetImage(id);
    Eigen::Vector2d xy;
    EXPECT_TRUE(rec.CameraOf(image).ProjectPoint(image.cam_from_world * x, &xy));
    image.points2D.push_back(Point2D{xy, kInvalidPoint3DId});
    image.points2D.push_back(Point2D{xy + Eigen::Vector2d(3, 4), kInvalidPoint3DId});
  }
  rec.AddPoint3D(x, {{1, 0}, {2, 0}});
  return rec;
}

TEST(Reconstruction, LinksAndStatistics) {
  Reconstruction rec = TwoViewModel();
  rec.Validate("test");
  EXPECT_EQ(rec.NumObservations(), 2u);
  EXPECT_DOUBLE_EQ(rec.MeanTrackLength(), 2.0);
  EXPECT_NEAR(rec.ComputeMeanReprojectionError(), 0.0, 1e-12);
  const point3D_t id = rec.Points3D().begin()->first;
  EXPECT_EQ(rec.GetImage(1).points2D[0].point3D_id, id);
  EXPECT_THROW(rec.AddObservation(id, {1, 0}), Error);  // Already linked.
  rec.AddObservation(id, {1, 1});                       // Second obs in image 1 is allowed here.
  rec.UpdatePoint3DErrors();
  EXPECT_NEAR(rec.GetPoint3D(id).error, 5.0 / 3.0, 1e-9);
  EXPECT_EQ(rec.TrackLengthHistogram().at(3), 1u);
}

TEST(Reconstruction, DeletingObservationsDropsShortTracks) {
  Reconstruction rec = TwoViewModel();
  rec.DeleteObservation(2, 0);
  EXPECT_TRUE(rec.Points3D().empty());
  EXPECT_FALSE(rec.GetImage(1).points2D[0].HasPoint3D());
  rec.Validate("test");
}

TEST(Reconstruction, DeleteImageUnlinks) {
  Reconstruction rec = TwoViewModel();
  rec.DeleteImage(1);
  EXPECT_TRUE(rec.Points3D().empty());
  EXPECT_EQ(rec.Images().size(), 1u);
  rec.Validate("test");
}

TEST(Reconstruction, ValidateReportsBrokenLinks) {
  Reconstruction rec = TwoViewModel();
  Point3D dangling;
  dangling.track.push_back({7, 0});
  rec.InsertPoint3DUnlinked(99, dangling);
  try {
    rec.Validate("model/points3D.bin");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("model/points3D.bin: point 99"), std::string::npos)
        << e.what();
  }
}

TEST(Reconstruction, ValidateReportsUnknownCamera) {
  Reconstruction rec = TwoViewModel();
  rec.GetImage(2).camera_id = 5;
  EXPECT_THROW(rec.Validate("m"), Error);
}

TEST(IdMap, RemembersInsertionOrder) {
  IdMap<int, int> map;
  map.insert(5, 50);
  map.insert(2, 20);
  map.insert(9, 90);
  map.insert(2, 21);  // Replacement keeps its place.
  EXPECT_EQ(map.InsertionOrder(), (std::vector<int>{5, 2, 9}));
  EXPECT_EQ(map.begin()->first, 2);
  map.erase(5);
  EXPECT_EQ(map.InsertionOrder(), (std::vector<int>{2, 9}));
  EXPECT_EQ(map.MaxId(), 9);
}

}  // namespace
}  // namespace densesfm
