// The sparse rescue's calibration runs (docs/BENCHMARKS.md, "Initial
// SfM"): rescues the images of IMAGES that MODEL lacks, after
// deleting the named images from it, and prints the rescue report. A huge
// MIN_INLIERS and a MIN_CORRELATION/MIN_CONTRAST of -2 send every pose through
// the photometric check and accept it, so the report shows each score.
//
//   rescue_probe IMAGES MODEL MIN_INLIERS MIN_CORRELATION MIN_CONTRAST OUT|- [DELETE...]
#include <iostream>
#include <string>

#include "densesfm/io/colmap_model.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/sparse_rescue.h"
#include "densesfm/util/error.h"

int main(int argc, char** argv) {
  using namespace densesfm;
  if (argc < 7) {
    std::cerr << "usage: rescue_probe IMAGES MODEL MIN_INLIERS MIN_CORRELATION MIN_CONTRAST OUT|- "
                 "[DELETE...]\n";
    return 2;
  }
  try {
    Reconstruction model = ReadColmapModel(argv[2]);
    for (int k = 7; k < argc; ++k) {
      if (const Image* image = model.FindImageWithName(argv[k])) model.DeleteImage(image->image_id);
    }
    SparseRescueOptions options;
    options.min_num_inliers = std::stoi(argv[3]);
    options.min_photometric_correlation = std::stod(argv[4]);
    options.min_photometric_contrast = std::stod(argv[5]);
    const SparseRescueSummary summary = RescueUnregisteredImages(
        options, MatchingOptions{}, argv[1], ListInputImages(argv[1]).images, &model);
    std::cout << summary.Report() << "\n";
    if (std::string(argv[6]) != "-") WriteColmapModel(model, argv[6], ModelFormat::kText);
  } catch (const std::exception& e) {
    std::cerr << "rescue_probe: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
