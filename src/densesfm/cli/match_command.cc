// `densesfm match`: dense two-view matching (EpiPM or a TorchScript plug-in)
// of an image folder into a match store, whole or one shard of a pair list;
// `densesfm pairs`: the pair list `match` and `reconstruct` select;
// `densesfm export-matches`: the store as plain text.

#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/matching/match_images.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/pipeline_config.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/shard.h"
#include "densesfm/util/threads.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct MatchArgs {
  std::string images;
  std::string output;
  std::string pairs;
  std::string shard;
  std::string config_file;
  int threads = -1;  // -1: all cores, as the other commands.
  MatchingOptions options;
};

// The names `reconstruct` matches: the readable photos, byte-identical copies
// left out (pipeline/image_list.h).
std::vector<std::string> InputImageNames(const std::string& images) {
  const ImageListResult listing = ListInputImages(images);
  for (const std::string& warning : listing.warnings) spdlog::warn("{}", warning);
  std::vector<std::string> names;
  for (const ListedImage& image : listing.images) names.push_back(image.name);
  return names;
}

// --config FILE (reconstruct's JSON options): its matching section gives
// every matching option, so that pairs, match and reconstruct agree.
MatchingOptions ResolveMatchingOptions(const MatchArgs& args, const CLI::App& cmd) {
  MatchingOptions options = args.options;
  if (!args.config_file.empty()) {
    for (const CLI::Option* option : cmd.get_options()) {
      const std::string name = option->get_name();
      if (option->count() > 0 &&
          (name == "--matcher" || name == "--max-image-size" || name == "--top-k" ||
           name == "--nms-radius" || name == "--certainty-threshold" || name == "--max-matches" ||
           name == "--mutual-check-px" || name == "--refine-off-epipolar" ||
           name.starts_with("--subpixel"))) {
        ThrowError("{}: --config gives the matching options; leave out {}", args.config_file, name);
      }
    }
    PipelineConfig config;
    ApplyPipelineConfigFile(args.config_file, &config);
    config.Propagate();
    options = config.matching;
  }
  options.num_threads = ResolveThreadCount(args.threads);
  options.Check();
  return options;
}

void RunMatch(const MatchArgs& args, const CLI::App& cmd) {
  const MatchingOptions options = ResolveMatchingOptions(args, cmd);
  const Shard shard = args.shard.empty() ? Shard() : ParseShard(args.shard, "--shard");
  if (!shard.IsWhole() && args.pairs.empty()) {
    ThrowError("--shard {} needs --pairs FILE (densesfm pairs), so every task splits one list",
               args.shard);
  }
  const auto names = ListImages(args.images);
  if (names.size() < 2)
    ThrowError("{}: need at least two images, found {}", args.images, names.size());
  std::vector<ImagePair> pairs = args.pairs.empty() ? SelectPairs(args.images, names, options)
                                                    : ReadPairsFile(args.pairs, names);
  const auto [begin, end] = shard.Range(pairs.size());
  if (!shard.IsWhole()) {
    spdlog::info("match: shard {} is pairs {}-{} of {}", shard.ToString(), begin, end,
                 pairs.size());
    pairs = std::vector<ImagePair>(pairs.begin() + static_cast<std::ptrdiff_t>(begin),
                                   pairs.begin() + static_cast<std::ptrdiff_t>(end));
  }
  MatchStore store(args.output);
  const MatchSummary s = MatchImages(args.images, names, pairs, options, store);
  fmt::print("{} pairs: {} matched, {} already stored, {} failed; {} matches\n", s.num_pairs,
             s.num_computed - s.num_failed, s.num_skipped, s.num_failed, s.num_matches);
}

void RunPairs(const MatchArgs& args, const CLI::App& cmd) {
  const MatchingOptions options = ResolveMatchingOptions(args, cmd);
  const auto names = InputImageNames(args.images);
  PairSelectionSummary selection;
  const std::vector<ImagePair> pairs = SelectPairs(args.images, names, options, &selection);
  WritePairsFile(args.output, pairs,
                 fmt::format("densesfm pairs of {} images: NAME_A NAME_B per line", names.size()));
  fmt::print("{} pairs of {} images written to {} ({}, {:.1f} s{})\n", pairs.size(), names.size(),
             args.output, selection.method, selection.seconds,
             selection.num_verified_candidates > 0
                 ? fmt::format(", {} retrieved pairs verified", selection.num_verified_candidates)
                 : "");
}

// The options that choose the pairs, shared by `match` and `pairs`.
void AddPairSelectionOptions(CLI::App* cmd, MatchArgs* args) {
  MatchingOptions& o = args->options;
  cmd->add_option("--config", args->config_file,
                  "reconstruct's JSON options (--print-config); its matching section applies")
      ->check(CLI::ExistingFile);
  cmd->add_option("--matcher", o.matcher,
                  "epipm (built-in) or torchscript:PATH (LibTorch module + PATH.json sidecar)")
      ->capture_default_str();
  cmd->add_option("--max-image-size", o.max_image_size, "Longest side at matching resolution")
      ->capture_default_str();
  cmd->add_option("--pair-selection", o.pair_selection,
                  "auto (exhaustive up to 40 images, else retrieval), exhaustive, retrieval (VLAD "
                  "shortlists ranked by SIFT inliers) or sequential:K (the next K images by name)")
      ->capture_default_str();
  cmd->add_option("--top-k", o.pair_top_k, "Partners per image with retrieval")
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "Worker threads (-1: all cores)")
      ->capture_default_str();
}

}  // namespace

void RegisterMatchCommand(CLI::App& app) {
  auto args = std::make_shared<MatchArgs>();
  CLI::App* cmd = app.add_subcommand("match", "Dense two-view matching of an image folder");
  cmd->add_option("--images", args->images, "Image directory")->required();
  cmd->add_option("--output", args->output,
                  "Match store directory (resumable; several processes may fill it at once)")
      ->required();
  cmd->add_option("--pairs", args->pairs, "COLMAP pair list (NAME_A NAME_B per line)");
  cmd->add_option("--shard", args->shard,
                  "Match only the I-th of N equal consecutive blocks of --pairs (I/N, 0-based)");
  AddPairSelectionOptions(cmd, args.get());
  MatchingOptions& o = args->options;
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
  cmd->callback([args, cmd] { RunMatch(*args, *cmd); });
}

void RegisterPairsCommand(CLI::App& app) {
  auto args = std::make_shared<MatchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "pairs",
      "Write the image pairs reconstruct matches (the readable photos), for match --shard");
  cmd->add_option("images", args->images, "Image directory")->required();
  cmd->add_option("output", args->output, "Pair list to write (NAME_A NAME_B per line)")
      ->required();
  AddPairSelectionOptions(cmd, args.get());
  cmd->callback([args, cmd] { RunPairs(*args, *cmd); });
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
