// `densesfm match`: dense two-view matching (EpiPM or a TorchScript plug-in)
// of an image folder into a match store; `densesfm export-matches`: the store as plain text.

#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/matching/match_images.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct MatchArgs {
  std::string images;
  std::string output;
  std::string pairs;
  int threads = -1;  // -1: all cores, as the other commands.
  MatchingOptions options;
};

void RunMatch(MatchArgs args) {
  args.options.num_threads = ResolveThreadCount(args.threads);
  args.options.Check();
  const auto names = ListImages(args.images);
  if (names.size() < 2) ThrowError("{}: need at least two images, found {}", args.images, names.size());
  const std::vector<ImagePair> pairs = args.pairs.empty()
                                           ? SelectPairs(args.images, names, args.options)
                                           : ReadPairsFile(args.pairs, names);
  MatchStore store(args.output);
  const MatchSummary s = MatchImages(args.images, names, pairs, args.options, store);
  fmt::print("{} pairs: {} matched, {} already stored, {} failed; {} matches\n", s.num_pairs,
             s.num_computed - s.num_failed, s.num_skipped, s.num_failed, s.num_matches);
}

}  // namespace

void RegisterMatchCommand(CLI::App& app) {
  auto args = std::make_shared<MatchArgs>();
  CLI::App* cmd = app.add_subcommand("match", "Dense two-view matching of an image folder");
  cmd->add_option("--images", args->images, "Image directory")->required();
  cmd->add_option("--output", args->output, "Match store directory (resumable)")->required();
  cmd->add_option("--pairs", args->pairs, "COLMAP pair list (NAME_A NAME_B per line)");
  MatchingOptions& o = args->options;
  cmd->add_option("--matcher", o.matcher,
                  "epipm (built-in) or torchscript:PATH (LibTorch module + PATH.json sidecar)")
      ->capture_default_str();
  cmd->add_option("--max-image-size", o.max_image_size, "Longest side at matching resolution")
      ->capture_default_str();
  cmd->add_option("--nms-radius", o.nms_radius,
                  "NMS radius in matching px (-1: 4 for >= 1 MP images, else 2)")
      ->capture_default_str();
  cmd->add_option("--certainty-threshold", o.certainty_threshold,
                  "Sampling threshold (-1: the matcher's, 0.5 for EpiPM)")
      ->capture_default_str();
  cmd->add_option("--max-matches", o.max_matches_per_pair, "Cap per pair (0: none)")
      ->capture_default_str();
  cmd->add_option("--mutual-check-px", o.mutual_check_px, "Bidirectional check in matching px")
      ->capture_default_str();
  cmd->add_option("--refine-off-epipolar", o.refine_off_epipolar,
                  "EpiPM: move matches up to 1.5 dense px across the SIFT F's epipolar lines")
      ->capture_default_str();
  cmd->add_option("--subpixel-max-image-size", o.subpixel_max_image_size,
                  "Refine matches to sub-pixel at this longest side (0: off)")
      ->capture_default_str();
  cmd->add_option("--subpixel-window-radius", o.subpixel_window_radius,
                  "Sub-pixel window radius in pixels at that resolution")
      ->capture_default_str();
  cmd->add_option("--subpixel-min-zncc", o.subpixel_min_zncc,
                  "Keep the dense position where the refined window correlates less")
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "Worker threads (-1: all cores)")
      ->capture_default_str();
  cmd->add_option("--top-k", o.pair_top_k, "Partners per image above 40 images")
      ->capture_default_str();
  cmd->callback([args] { RunMatch(*args); });
}

void RegisterExportMatchesCommand(CLI::App& app) {
  auto matches = std::make_shared<std::string>();
  auto output = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("export-matches", "Export a match store as text");
  cmd->add_option("--matches", *matches, "Match store directory")->required();
  cmd->add_option("--output", *output, "Text file: per pair 'NAME_A NAME_B N' + N lines")
      ->required();
  cmd->callback([matches, output] {
    if (!fs::is_directory(*matches)) ThrowError("{}: match directory does not exist", *matches);
    ExportMatchesText(MatchStore(*matches), *output);
  });
}

}  // namespace densesfm::cli
